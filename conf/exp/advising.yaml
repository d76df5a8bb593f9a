# @package _global_
# Beyond the paper: the action-advising family (SPEC.md, "Advising strategies"). Five strategies
# x budgets {100, 500, 2,000, 10,000, inf} under drift at rho = omega = 0.8 and at rho = 1,
# omega = 0.6, and under the bias experiment at the same two settings; 50 seeds x 1,000 episodes
# (runs=...). Within a setting every strategy and budget runs on the same seeds with the same
# random numbers (budgets are not folded into run keys), so they compare pair by pair. The
# thresholds are the defaults of conf/advice/grid.yaml (docs/SPEC_READINGS.md says why).
experiment: advising
report:
  advising: true
parts:
  - {name: drift-always-rho0.8-omega0.8, exp: drift, overrides: [advice.strategy=always, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: drift-importance-rho0.8-omega0.8, exp: drift, overrides: [advice.strategy=importance, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: drift-mistake-rho0.8-omega0.8, exp: drift, overrides: [advice.strategy=mistake, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: drift-ask_uncertain-rho0.8-omega0.8, exp: drift, overrides: [advice.strategy=ask_uncertain, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: drift-ask_important-rho0.8-omega0.8, exp: drift, overrides: [advice.strategy=ask_important, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: drift-always-rho1.0-omega0.6, exp: drift, overrides: [advice.strategy=always, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: drift-importance-rho1.0-omega0.6, exp: drift, overrides: [advice.strategy=importance, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: drift-mistake-rho1.0-omega0.6, exp: drift, overrides: [advice.strategy=mistake, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: drift-ask_uncertain-rho1.0-omega0.6, exp: drift, overrides: [advice.strategy=ask_uncertain, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: drift-ask_important-rho1.0-omega0.6, exp: drift, overrides: [advice.strategy=ask_important, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-always-rho0.8-omega0.8, exp: bias, overrides: [advice.strategy=always, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-importance-rho0.8-omega0.8, exp: bias, overrides: [advice.strategy=importance, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-mistake-rho0.8-omega0.8, exp: bias, overrides: [advice.strategy=mistake, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-ask_uncertain-rho0.8-omega0.8, exp: bias, overrides: [advice.strategy=ask_uncertain, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-ask_important-rho0.8-omega0.8, exp: bias, overrides: [advice.strategy=ask_important, 'advice.rho=[0.8]', 'advice.omega=[0.8]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-always-rho1.0-omega0.6, exp: bias, overrides: [advice.strategy=always, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-importance-rho1.0-omega0.6, exp: bias, overrides: [advice.strategy=importance, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-mistake-rho1.0-omega0.6, exp: bias, overrides: [advice.strategy=mistake, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-ask_uncertain-rho1.0-omega0.6, exp: bias, overrides: [advice.strategy=ask_uncertain, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}
  - {name: bias-ask_important-rho1.0-omega0.6, exp: bias, overrides: [advice.strategy=ask_important, 'advice.rho=[1.0]', 'advice.omega=[0.6]', 'advice.budget=[100,500,2000,10000,inf]']}

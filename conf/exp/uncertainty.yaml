# @package _global_
# Drift with goal-perception noise: sigma swept at rho = omega = 0.8.
defaults:
  - override /env: drift
  - override /teachers: drift_specialists
  - override /selection: goal

experiment: uncertainty
advice:
  rho: [0.8]
  omega: [0.8]
  sigma: [0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]

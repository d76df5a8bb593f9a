# The paper's quantitative claims (Mesto & Cruz, ACRA 2025; the source shared/paper.tex), typed in by
# hand once, here and nowhere else. mtjax.audit.claims measures each one from a run's own outputs.
#
# Per claim:
#   id        short name used by the report and the consistency checks
#   text      what the paper claims, in a few words
#   kind      value | share | ratio | range | threshold | inequality
#   claimed   the number as printed (percentages as printed, e.g. 93.16 for 93.16%); a
#             [low, high] pair for a range; the bound for an inequality
#   op        inequality only: ">" or "<" (measured op claimed)
#   spread    the "±" printed beside a value, if any (its reading is checked for consistency)
#   pair      id of the success-rate claim printed with a return claim (same configuration)
#   scale     the measured quantity times scale is compared to the claim (100 for percentages)
#   measure   which measured quantity it maps to: quantity (see mtjax.analysis.measures.QUANTITIES), the
#             experiment and configuration ("where") of the runs it reads, and arguments
#   comparable  false (with "why") where the paper's definition cannot be matched; the value is
#             still measured under the stated reading but the verdict is "not comparable"
#   note      how the paper's wording was read, where it leaves room
#   where     section / table / figure of the paper, and a short quote

setup:
  # The paper's own setup (Table 1, Table 3, Sec. 4): the consistency checks use these.
  reward: {goal: 10.0, step: -0.1, timeout: -10.0}
  max_steps: 100
  grid: [10, 10]
  drift_goals: [[0, 0], [0, 9], [9, 0], [9, 9], [5, 5]]
  runs_per_config: 50
  episodes_per_run: 1000
  configurations: 25
  teachers: 5
  drift_interval: 10
  totals:
    # Counts the paper prints, and the setup numbers whose product they should be.
    - {text: "runs of the drift (or bias) experiment", claimed: 1250, product: [configurations, runs_per_config], where: "Sec. 4.1: \"totalling 1,250 independent experimental runs\""}
    - {text: "training episodes of the drift experiment", claimed: 1250000, product: [configurations, runs_per_config, episodes_per_run], where: "Tab. 3: \"Total training episodes 1,250,000\""}
    - {text: "episodes of the baseline", claimed: 50000, product: [runs_per_config, episodes_per_run], where: "Fig. 2 caption: \"18.1% success across 50,000 episodes\""}
  where: "Tab. 1 (hyperparameters), Tab. 3 (drift parameters)"

claims:
  - id: baseline_return
    text: No-teacher Q-learning under drift, mean return
    kind: value
    claimed: -15.83
    pair: baseline_success
    measure: {quantity: mean_return, experiment: baseline}
    where: "Sec. 5.2, Fig. 2 caption, Tab. 4: \"Q-learning achieves -15.83 average reward and 18.1% success\""

  - id: baseline_success
    text: No-teacher Q-learning under drift, success rate (%)
    kind: value
    claimed: 18.1
    scale: 100
    measure: {quantity: success_rate, experiment: baseline}
    where: "Sec. 5.2, Tab. 4: \"-15.83 average reward and 18.1% success across 50,000 episodes\""

  - id: optimal_return
    text: Drift, optimal configuration rho=1, omega=1, mean return
    kind: value
    claimed: 9.23
    spread: 0.43
    pair: optimal_success
    measure: {quantity: mean_return, experiment: drift, where: {rho: 1.0, omega: 1.0}}
    where: "Tab. 4, Fig. 3 caption: \"Optimal performance (9.23) achieved at rho=1.0, omega=1.0\""

  - id: optimal_success
    text: Drift, optimal configuration rho=1, omega=1, success rate (%)
    kind: value
    claimed: 85.0
    scale: 100
    measure: {quantity: success_rate, experiment: drift, where: {rho: 1.0, omega: 1.0}}
    where: "Tab. 4: \"Optimal (rho=1.0, omega=1.0) 9.23 +- 0.43, 85.0%\""

  - id: medium_return
    text: Drift, medium configuration rho=0.6, omega=0.6, mean return
    kind: value
    claimed: 0.45
    spread: 2.31
    pair: medium_success
    measure: {quantity: mean_return, experiment: drift, where: {rho: 0.6, omega: 0.6}}
    where: "Tab. 4: \"Medium (rho=0.6, omega=0.6) 0.45 +- 2.31, 52.3%\""

  - id: medium_success
    text: Drift, medium configuration rho=0.6, omega=0.6, success rate (%)
    kind: value
    claimed: 52.3
    scale: 100
    measure: {quantity: success_rate, experiment: drift, where: {rho: 0.6, omega: 0.6}}
    where: "Tab. 4: \"Medium (rho=0.6, omega=0.6) 0.45 +- 2.31, 52.3%\""

  - id: poor_return
    text: Drift, poor configuration rho=0.2, omega=0.2, mean return
    kind: value
    claimed: -14.85
    spread: 11.23
    pair: poor_success
    measure: {quantity: mean_return, experiment: drift, where: {rho: 0.2, omega: 0.2}}
    where: "Tab. 4: \"Poor (rho=0.2, omega=0.2) -14.85 +- 11.23, 18.1%\""

  - id: poor_success
    text: Drift, poor configuration rho=0.2, omega=0.2, success rate (%)
    kind: value
    claimed: 18.1
    scale: 100
    measure: {quantity: success_rate, experiment: drift, where: {rho: 0.2, omega: 0.2}}
    where: "Tab. 4: \"Poor (rho=0.2, omega=0.2) -14.85 +- 11.23, 18.1%\""

  - id: medium_reaches_zero
    text: Drift, the medium configuration reaches the success boundary (mean return >= 0)
    kind: inequality
    op: ">"
    claimed: 0.0
    measure: {quantity: mean_return, experiment: drift, where: {rho: 0.6, omega: 0.6}}
    where: "Fig. 4 caption: \"Medium (rho=0.6, omega=0.6, orange) reaches success threshold\"; Fig. 3: \"success boundary (zero reward)\""

  - id: threshold_rho
    text: Drift, availability threshold rho >= 0.6
    kind: threshold
    claimed: 0.6
    measure: {quantity: threshold, experiment: drift, factor: rho, other: omega, boundary: 0.0}
    note: >-
      Read as: the smallest rho at which the mean return (with omega at its highest level) is at
      or above the paper's success boundary, zero reward, and stays there for every larger rho.
    where: "Abstract, Sec. 5.3, Fig. 3: \"Clear phase transition occurs at rho >= 0.6 and omega >= 0.6\""

  - id: threshold_omega
    text: Drift, accuracy threshold omega >= 0.6
    kind: threshold
    claimed: 0.6
    measure: {quantity: threshold, experiment: drift, factor: omega, other: rho, boundary: 0.0}
    note: >-
      Read as: the smallest omega at which the mean return (with rho at its highest level) is at
      or above zero reward, and stays there for every larger omega.
    where: "Abstract, Sec. 5.3, Fig. 3: \"Clear phase transition occurs at rho >= 0.6 and omega >= 0.6\""

  - id: below_threshold_return
    text: Drift, configurations below a threshold (rho < 0.6 or omega < 0.6) match baseline, mean return
    kind: value
    claimed: -15.83
    measure: {quantity: below_threshold_return, experiment: drift, level: 0.6}
    note: Mean over the runs of every configuration with rho < 0.6 or omega < 0.6.
    where: "Sec. 5.3: \"Below these thresholds, performance matches baseline failure (-15.83)\""

  - id: eta_sq_omega
    text: Drift, two-way ANOVA effect size of accuracy, eta^2(omega)
    kind: value
    claimed: 0.31
    measure: {quantity: eta_sq, experiment: drift, factor: omega}
    note: eta^2 = SS_factor / SS_total of per-run mean return (balanced design).
    where: "Sec. 5.3: \"effect sizes eta^2 = 0.31 versus 0.21\""

  - id: eta_sq_rho
    text: Drift, two-way ANOVA effect size of availability, eta^2(rho)
    kind: value
    claimed: 0.21
    measure: {quantity: eta_sq, experiment: drift, factor: rho}
    where: "Sec. 5.3: \"effect sizes eta^2 = 0.31 versus 0.21\""

  - id: omega_beats_rho
    text: Drift, accuracy matters more than availability, eta^2(omega) - eta^2(rho) > 0
    kind: inequality
    op: ">"
    claimed: 0.0
    measure: {quantity: eta_sq_difference, experiment: drift, factor: omega, other: rho}
    where: "Sec. 5.3: \"Accuracy (omega) impacts performance more strongly than availability (rho)\""

  - id: cohens_d
    text: Drift, optimal configuration vs baseline, Cohen's d > 2
    kind: inequality
    op: ">"
    claimed: 2.0
    measure:
      quantity: cohens_d
      experiment: drift
      where: {rho: 1.0, omega: 1.0}
      versus: {experiment: baseline}
    note: Pooled-SD Cohen's d of per-run mean returns.
    where: "Sec. 5.5: \"confirmed by a large effect size (Cohen's d > 2.0, p < 10^-6)\""

  - id: improvement_159
    text: Drift, optimal configuration improves on baseline by 159%
    kind: ratio
    claimed: 159
    compares: [optimal_return, baseline_return]
    scale: 100
    measure:
      quantity: improvement
      experiment: drift
      where: {rho: 1.0, omega: 1.0}
      versus: {experiment: baseline}
    note: Read as the relative change of mean return, (R - R_baseline) / |R_baseline| x 100%.
    where: "Abstract, Fig. 4 caption, Sec. 5.3: \"achieving 159% improvement over baseline\""

  - id: recovery_optimal
    text: Drift, episodes to recover after a drift, optimal configuration (2-3)
    kind: range
    claimed: [2, 3]
    measure: {quantity: recovery_episodes, experiment: drift, where: {rho: 1.0, omega: 1.0}}
    note: >-
      "Recover" is read as the first successful episode after a drift (mtjax.analysis.tables
      .recovery_episodes: 0 when the first episode after the drift succeeds, censored at tau).
      Sec. 2 attributes the same numbers to conservative vs aggressive teachers, which the drift
      experiment (identical reward profiles) does not contain; the Sec. 5.3 reading is used.
    where: "Sec. 5.3: \"agents recover baseline performance within 2-3 episodes post-drift\"; Sec. 2: \"2-3 episodes versus 4-5\""

  - id: recovery_medium
    text: Drift, episodes to recover after a drift, medium configuration (4-5)
    kind: range
    claimed: [4, 5]
    measure: {quantity: recovery_episodes, experiment: drift, where: {rho: 0.6, omega: 0.6}}
    note: As recovery_optimal.
    where: "Sec. 5.3: \"Medium configurations (rho=0.6, omega=0.6) require 4-5 episodes for recovery\""

  - id: share_t4
    text: Bias, selection share of the conservative teacher T4 (%)
    kind: share
    claimed: 93.16
    scale: 100
    measure: {quantity: share, experiment: bias, teachers: [4]}
    note: Advised steps of T4 over all advised steps, pooled over all runs of the experiment.
    where: "Abstract, Fig. 1 caption, Tab. 4: \"Teacher 4 (Conservative) dominates with 93.16% selection\""

  - id: share_t0
    text: Bias, selection share of the high-reward teacher T0 (%)
    kind: share
    claimed: 1.49
    scale: 100
    measure: {quantity: share, experiment: bias, teachers: [0]}
    where: "Tab. 4: \"High Reward (T0) Sel. 1.49%\""

  - id: share_t1_t3
    text: Bias, joint selection share of T1-T3 (%)
    kind: share
    claimed: 5.35
    scale: 100
    measure: {quantity: share, experiment: bias, teachers: [1, 2, 3]}
    where: "Sec. 5.1: \"Intermediate teachers (T1-T3) collectively garnered only 5.35%\""

  - id: configs_led_by_t4
    text: Bias, configurations in which T4 has the largest share (24 of 25)
    kind: value
    claimed: 24
    measure: {quantity: configs_led, experiment: bias, teacher: 4}
    where: "Sec. 5.1: \"holding across 24 of 25 configurations tested\""

  - id: cramers_v
    text: Bias, Cramer's V of the selection counts
    kind: value
    claimed: 0.867
    measure: {quantity: cramers_v, experiment: bias}
    note: >-
      Read as the goodness-of-fit V of the pooled teacher counts against uniform selection,
      sqrt(chi^2 / (N (k - 1))), the reading that tests "preference for the conservative teacher".
    where: "Sec. 5.5: \"the overwhelming preference for the conservative teacher (93.16%) is highly significant (Cramer's V = 0.867)\""

  - id: reward_vs_selection
    text: Bias, goal reward correlates negatively with selection share (Pearson r < 0)
    kind: inequality
    op: "<"
    claimed: 0.0
    measure: {quantity: pearson, experiment: bias, parameter: goal}
    note: Pearson r over the five teachers of r_goal and the pooled selection share.
    where: "Sec. 6.1: \"reward magnitude inversely correlates with selection frequency\""

  - id: sigma0_return
    text: Uncertainty, perfect goal knowledge sigma=0, mean return
    kind: value
    claimed: -0.85
    spread: 0.31
    pair: sigma0_success
    measure: {quantity: mean_return, experiment: uncertainty, where: {sigma: 0.0}}
    where: "Sec. 5.4, Tab. 4: \"Perfect goal knowledge (sigma=0.0) yields -0.85 +- 0.31 reward with 66% success rate\""

  - id: sigma0_success
    text: Uncertainty, sigma=0, success rate (%)
    kind: value
    claimed: 66
    scale: 100
    measure: {quantity: success_rate, experiment: uncertainty, where: {sigma: 0.0}}
    where: "Sec. 5.4, Tab. 4: \"-0.85 +- 0.31 reward with 66% success rate\""

  - id: sigma1_return
    text: Uncertainty, moderate noise sigma=1, mean return
    kind: value
    claimed: 2.11
    spread: 0.28
    pair: sigma1_success
    measure: {quantity: mean_return, experiment: uncertainty, where: {sigma: 1.0}}
    where: "Sec. 5.4, Tab. 4: \"moderate uncertainty (sigma=1.0) achieves 2.11 +- 0.28 reward with 77% success rate\""

  - id: sigma1_success
    text: Uncertainty, sigma=1, success rate (%)
    kind: value
    claimed: 77
    scale: 100
    measure: {quantity: success_rate, experiment: uncertainty, where: {sigma: 1.0}}
    where: "Sec. 5.4, Tab. 4: \"2.11 +- 0.28 reward with 77% success rate\""

  - id: sigma3_return
    text: Uncertainty, high noise sigma=3, mean return
    kind: value
    claimed: -2.45
    spread: 0.52
    pair: sigma3_success
    measure: {quantity: mean_return, experiment: uncertainty, where: {sigma: 3.0}}
    where: "Tab. 4: \"High (sigma=3.0) -2.45 +- 0.52, 41%\""

  - id: sigma3_success
    text: Uncertainty, sigma=3, success rate (%)
    kind: value
    claimed: 41
    scale: 100
    measure: {quantity: success_rate, experiment: uncertainty, where: {sigma: 3.0}}
    where: "Tab. 4: \"High (sigma=3.0) -2.45 +- 0.52, 41%\""

  - id: sigma_gain_348
    text: Uncertainty, sigma=1 improves on sigma=0 by 348%
    kind: ratio
    claimed: 348
    compares: [sigma1_return, sigma0_return]
    scale: 100
    measure:
      quantity: improvement
      experiment: uncertainty
      where: {sigma: 1.0}
      versus: {experiment: uncertainty, where: {sigma: 0.0}}
    note: Read as (R(sigma=1) - R(sigma=0)) / |R(sigma=0)| x 100%.
    where: "Sec. 5.4, Fig. 5 caption: \"Moderate uncertainty (sigma=1.0) improves performance 348% over perfect knowledge\""

  - id: sigma1_beats_sigma0
    text: Uncertainty, moderate noise beats perfect knowledge, R(sigma=1) - R(sigma=0) > 0
    kind: inequality
    op: ">"
    claimed: 0.0
    measure:
      quantity: difference
      experiment: uncertainty
      where: {sigma: 1.0}
      versus: {experiment: uncertainty, where: {sigma: 0.0}}
    where: "Sec. 5.4: \"moderate goal uncertainty improves performance\""

  - id: diversity_sigma0
    text: Uncertainty, selection diversity at sigma=0
    kind: value
    claimed: 0.42
    measure: {quantity: diversity, experiment: uncertainty, where: {sigma: 0.0}}
    note: >-
      The paper does not define "selection diversity". Read here as the normalised Shannon
      entropy of the pooled teacher selection shares, H(p) / log k (0: one teacher, 1: uniform).
    where: "Sec. 5.4: \"Teacher selection diversity increases from 0.42 (perfect knowledge) to 0.71\""

  - id: diversity_sigma1
    text: Uncertainty, selection diversity at sigma=1
    kind: value
    claimed: 0.71
    measure: {quantity: diversity, experiment: uncertainty, where: {sigma: 1.0}}
    note: As diversity_sigma0.
    where: "Sec. 5.4: \"Teacher selection diversity increases from 0.42 (perfect knowledge) to 0.71 (moderate uncertainty)\""

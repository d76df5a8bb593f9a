# @package _global_
# Every open reading of the paper (SPEC.md's options) and the other selection rules, each part an
# experiment composed with one reading's overrides. Parts named like their experiment are the spec
# defaults (the claims table reads them); the audit's ablation section compares the rest to them.
experiment: ablation
report:
  audit: true
parts:
  # spec defaults
  - {name: drift, exp: drift}
  - {name: baseline, exp: baseline}
  - {name: bias, exp: bias}
  - {name: uncertainty, exp: uncertainty}
  # greedy ties to the lowest index (student and teachers, and argmin of wrong advice)
  - {name: drift-lowest_ties, exp: drift, overrides: [agent.random_ties=false]}
  - {name: baseline-lowest_ties, exp: baseline, overrides: [agent.random_ties=false]}
  - {name: bias-lowest_ties, exp: bias, overrides: [agent.random_ties=false]}
  - {name: uncertainty-lowest_ties, exp: uncertainty, overrides: [agent.random_ties=false]}
  # a time-out is truncation: bootstrap from the last state
  - {name: drift-bootstrap, exp: drift, overrides: [agent.bootstrap_timeout=true]}
  - {name: baseline-bootstrap, exp: baseline, overrides: [agent.bootstrap_timeout=true]}
  - {name: bias-bootstrap, exp: bias, overrides: [agent.bootstrap_timeout=true]}
  - {name: uncertainty-bootstrap, exp: uncertainty, overrides: [agent.bootstrap_timeout=true]}
  # fresh teachers for every run
  - {name: drift-per_run, exp: drift, overrides: [teachers.per_run=true]}
  - {name: bias-per_run, exp: bias, overrides: [teachers.per_run=true]}
  - {name: uncertainty-per_run, exp: uncertainty, overrides: [teachers.per_run=true]}
  # the perceived goal drawn once per episode, not at every step
  - {name: uncertainty-sigma_episode, exp: uncertainty, overrides: [advice.sigma_per_episode=true]}
  # cumulative-reward selection: random tie-breaking; credit every selected step
  - {name: bias-select_ties, exp: bias, overrides: [selection.random_ties=true]}
  - {name: bias-credit_selected, exp: bias, overrides: [selection.credit_selected=true]}
  # beyond the paper: other selection rules on the bias study
  - {name: bias-mean, exp: bias, overrides: [selection=mean]}
  - {name: bias-softmax, exp: bias, overrides: [selection=softmax]}
  - {name: bias-ucb, exp: bias, overrides: [selection=ucb]}
  - {name: bias-risk, exp: bias, overrides: [selection=risk]}

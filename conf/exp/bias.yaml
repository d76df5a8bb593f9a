# @package _global_
# Cumulative-reward students, fixed goal (9, 9), five teachers with different reward profiles.
defaults:
  - override /env: static
  - override /teachers: bias_profiles
  - override /selection: cumulative

experiment: bias
advice:
  rho: [0.2, 0.4, 0.6, 0.8, 1.0]
  omega: [0.2, 0.4, 0.6, 0.8, 1.0]
  sigma: [0.0]

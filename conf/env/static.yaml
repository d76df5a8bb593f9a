# GridWorld with one fixed goal (9, 9): no drift.
defaults:
  - drift
  - _self_

goals: [[9, 9]]

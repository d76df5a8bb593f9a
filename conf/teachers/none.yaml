# No teachers: Q-learning alone (advice is ignored; the tables record rho = 0).
name: none
random_start: true
episodes: 1000
per_run: false
profiles: []

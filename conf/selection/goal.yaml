# Teacher selection by goal similarity: argmin_i |g_i - perceived goal|_1 (the drift studies).
rule: goal
random_ties: false      # score rules: false gives ties to the lowest index
credit_selected: false  # score rules: true credits every step a teacher was selected, advised or not
temperature: 1.0        # softmax rule only
ucb_c: 1.0              # ucb rule only
risk_lambda: 1.0        # risk rule only

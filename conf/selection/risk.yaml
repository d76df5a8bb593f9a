# Mean credited reward minus risk_lambda * its standard deviation.
rule: risk
risk_lambda: 1.0

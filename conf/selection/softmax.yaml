# Draws teacher i with probability proportional to exp(mean_i / temperature).
rule: softmax
temperature: 1.0

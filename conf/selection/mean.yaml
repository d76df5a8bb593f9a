# argmax_i of the mean credited reward per consultation.
rule: mean

# @package _global_
# The whole paper: each part is composed as +exp=<part> plus the command line's overrides, run,
# and written into one output set (the `experiment` column names the part), then the report.
experiment: paper
parts: [drift, bias, baseline, uncertainty]
report:
  audit: true

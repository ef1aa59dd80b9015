# @package _global_
# The model the experiment names, as it is (no baseline).
baseline: none

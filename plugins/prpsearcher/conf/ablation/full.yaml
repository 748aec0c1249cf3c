# @package _global_
# The offline reasoner with every ability (the defaults); the reference row of ablation_offline.

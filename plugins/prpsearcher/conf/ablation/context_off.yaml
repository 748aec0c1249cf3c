# @package _global_
# No use of the text's context: colours and floor counts named in the text do not score
# candidates, classes the text mentions or the commonsense table relates get no attraction, what the
# text puts beside the target is not looked for beside a candidate, and named neighbours are not read
# for (no landmarks).
llm:
  text_colour_weight: 0.0
  storey_tolerance: 1.0e9
  mention_attraction: 0.05
  context_attraction: 0.0
  landmarks: false
  context_missing: 1.0

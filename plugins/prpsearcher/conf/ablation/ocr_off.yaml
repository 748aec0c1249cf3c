# @package _global_
# No reading: candidates are judged by colour, floors and shape; named targets need no name read.
llm:
  ocr: false

# @package _global_
# Table 2: every baseline, VLFM and PRPSearcher with its two ablations on the 605-task set
# (avos +experiment=main_table). The core summary (summary.md/csv/tex/json/png) plus
# main_table.md/csv/tex (paper method names and order, the Human row, the paper's SR ordering
# next to ours) are written to the sweep dir. Run in parallel with runner.workers=2 or
# hydra/launcher=joblib.
defaults:
  - override /dataset: citysim_605

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      agent: re,fbe,l3mvn,wmnav,stmr,vlfm,prpsearcher_wo_exploitation,prpsearcher_wo_exploration,prpsearcher

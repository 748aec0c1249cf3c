# The published CityAVOS evaluation set (605 tasks, target_information_605.json); needs the paper's simulator.
name: cityavos
subset: 605
subset_from: file
data_dir: ""

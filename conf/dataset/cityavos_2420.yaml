# All 2420 published CityAVOS tasks (target_information_2420.json); needs the paper's simulator.
name: cityavos
subset: 2420
subset_from: file
data_dir: ""

name: boxes_tasks
path: ${oc.env:AVOS_TEST_TASKS}

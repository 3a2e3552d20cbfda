"""Layer 3, the data: raw episode format, the recording loop, the dataset schema, the LeRobotDataset
converter, dataset cards and the hub. Imports `lerobot_rowturn.experts` and `lerobot_rowturn.sim` only for
recording; the format, schema, converter and cards never import the simulator (MuJoCo)."""

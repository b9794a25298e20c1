# worker: its owner fills this in.

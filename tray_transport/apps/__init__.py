"""Applications over the nodes: the `tray-transport` command-line tool, the demo and its
protocol, the data collection, the sample run."""

# Parameters of the view node (the graph over the Foxglove WebSocket protocol).
/**/view:
  ros__parameters:
    host: 127.0.0.1                         # where the WebSocket server listens (127.0.0.1: this host only; 0.0.0.0: every interface)
    port: 8765                              # its TCP port (Foxglove's default; 0: any free one, logged)
    discover_every_s: 1.0                   # how often the graph is looked through for new topics, s

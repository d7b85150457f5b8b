"""The command line: `pickcell ...` (app), its training and evaluation commands (learning), shared options and checks (support), choices."""

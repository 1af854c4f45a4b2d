"""Starting the node executables as processes: the closed-loop run API (:mod:`.closed_loop`)
and the process launcher (:mod:`.processes`).  Below the command line, above the nodes."""

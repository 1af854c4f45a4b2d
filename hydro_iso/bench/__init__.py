"""Benchmarks: the sections of ``hydro-iso bench`` (:mod:`.sections`), the ROS floor's child
processes (:mod:`.roles`), the offline loop speed (:mod:`.offline`) and the recorder's ramp
(:mod:`.recorder`).  The figures depend on the machine: not tests."""

"""``python -m servoreduce``: the command line of :mod:`studies.cli` (the packages are ``dynamics``, ``reduction``,
``studies``; this one only names the tool)."""

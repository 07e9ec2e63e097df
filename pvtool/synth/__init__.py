"""Synthetic rig logs (``pvtool synth``): an excitation operator (:mod:`.operator`) runs
the truth rig (:mod:`.truth_plant`) through the simulation engine, and a data acquisition
(:mod:`.acquisition`) records what a test bench would (:mod:`.logs`). It stands apart from
identification: the logs it writes are read back through the same readers as a rig's."""

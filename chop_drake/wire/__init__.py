"""CHOC on the wire: Drake's LCM robot protocol (:mod:`.protocol`), the
controller process ``serve`` (:mod:`.controller_loop`), the simulated
driver ``station`` (:mod:`.station`, its command gate :mod:`.gate`), their
records (:mod:`.records`) and command lines (:mod:`.commands`,
:mod:`.options`)."""

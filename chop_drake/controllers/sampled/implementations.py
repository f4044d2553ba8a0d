"""Which backends run the sampled CHOC's step, and the settings that
forbid the generated C one (a check of the configuration, run before any
system is built)."""

from chop_drake.systems.arms.registry import is_scorbot, model_kind

IMPLEMENTATIONS = ("python", "c")


def implementation_error(config):
    """(field, value, rule) of the first setting that forbids
    ``hardware.implementation``, or None.

    Args:
        config: a completed Config.
    """
    impl = config.hardware.implementation
    field = "hardware.implementation"
    if impl not in IMPLEMENTATIONS:
        return field, impl, f"must be one of {list(IMPLEMENTATIONS)}"
    if impl == "python":
        return None
    c = config.choc
    need = (
        (config.variant != "zoh", "variant", config.variant, "zoh"),
        (config.controller != "choc", "controller", config.controller,
         "choc"),
        (not config.hardware.float32, "hardware.float32",
         config.hardware.float32, "true (the C step is float32; the stm32 "
         "preset sets it)"),
        (not (is_scorbot(config.robot)
              and model_kind(config.robot) == "analytic"), "robot",
         config.robot.name, "the analytic Scorbot (the step kernel's model)"),
        (c.fpsi != "pd", "choc.fpsi", c.fpsi, "pd"),
        (config.adaptation.kind != "none", "adaptation.kind",
         config.adaptation.kind, "none (the estimator is not in the C step "
         "yet)"),
        (c.learning == "paper" and c.stack == "recorded", "choc.stack",
         c.stack, "none with learning: paper (the recorded stack's SVDs "
         "run on the host)"),
    )
    for bad, name, value, rule in need:
        if bad:
            return name, value, f"must be {rule} for {field}: c"
    return None

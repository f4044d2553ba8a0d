"""The robustness map's report (``chop-drake load-map``): its markdown
tables and its heat map, from the cells that
:func:`chop_drake.studies.campaign.load_map.load_cells` judged."""

import numpy as np

from chop_drake.studies.campaign.results import factor_table


def map_table(cells):
    """Markdown: per arm, a row per (variant, adaptation, change time), a
    column per factor; a cell that misses is marked ✗."""

    def text(c):
        e = c["after_change_error_rad"]
        return (c["status"] if not np.isfinite(e) else f"{e:.1e}") + (
            "" if c["holds"] else " ✗") + (
            " ~" if c.get("torque_chatter") else "")

    return factor_table(cells, ("arm", "variant", "adaptation",
                                "change_time"),
                        ("arm", "variant", "adaptation", "change (s)"), text)


def misses(cells):
    """Markdown table of the cells that miss, by name, and why."""
    bad = [c for c in cells if not c["holds"]]
    if not bad:
        return "Every cell holds.\n"
    return ("| arm | variant | adaptation | load factor | change (s) | why |\n"
            "|---|---|---|---|---|---|\n" + "".join(
                f"| {c['arm']} | {c['variant']} | {c['adaptation']} | "
                f"x{c['load_factor']:g} | {c['change_time']:g} | "
                f"{c['why']} |\n" for c in bad))


def chatter_table(cells):
    """Markdown table of the cells whose torque chatters from 10 s after
    the change (whether or not they hold their error goal)."""
    bad = [c for c in cells if c.get("torque_chatter")]
    if not bad:
        return "No cell's torque chatters.\n"
    return ("| arm | variant | adaptation | load factor | change (s) | joint "
            "| samples reversing | rms step (N·m) | of its range |\n"
            "|---|---|---|---|---|---|---|---|---|\n" + "".join(
                f"| {c['arm']} | {c['variant']} | {c['adaptation']} | "
                f"x{c['load_factor']:g} | {c['change_time']:g} | "
                f"{ch['joint']} | {ch['alternation']:.0%} | "
                f"{ch['step_rms_nm']:.3g} | "
                f"{ch['step_fraction_of_range']:.1%} |\n"
                for c in bad for ch in [c["torque_chatter"]]))


def plot_map(cells, path):
    """The heat map: one panel per arm, rows (variant, adaptation),
    columns (factor, change time); the color is the error from 10 s after
    the change, a cross marks a cell that misses and a tilde one that holds
    but whose torque chatters."""
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    arms = list(dict.fromkeys(c["arm"] for c in cells))
    rows = list(dict.fromkeys((c["variant"], c["adaptation"])
                              for c in cells))
    cols = sorted({(c["load_factor"], c["change_time"]) for c in cells})
    finite = [e for c in cells
              if np.isfinite(e := c["after_change_error_rad"]) and e > 0]
    norm = LogNorm(vmin=min(finite, default=1e-5),
                   vmax=max(finite, default=1e-1))
    fig = Figure(figsize=(0.55 * len(cols) + 3.0, 1.4 + 2.8 * len(arms)))
    axes = fig.subplots(len(arms), 1, squeeze=False,
                        gridspec_kw={"hspace": 0.75})[:, 0]
    image = None
    for ax, arm in zip(axes, arms, strict=True):
        grid = np.full((len(rows), len(cols)), np.nan)
        for c in cells:
            if c["arm"] != arm:
                continue
            i = rows.index((c["variant"], c["adaptation"]))
            j = cols.index((c["load_factor"], c["change_time"]))
            e = c["after_change_error_rad"]
            grid[i, j] = e if np.isfinite(e) and e > 0 else np.nan
            if not c["holds"]:
                ax.text(j, i, "x", ha="center", va="center", fontsize=9,
                        color="red", fontweight="bold")
            elif c.get("torque_chatter"):
                ax.text(j, i, "~", ha="center", va="center", fontsize=9,
                        color="orange", fontweight="bold")
        image = ax.imshow(grid, cmap="viridis_r", norm=norm, aspect="auto")
        ax.set_yticks(range(len(rows)),
                      [f"{v}, {'adaptive' if k != 'none' else 'nominal'}"
                       for v, k in rows], fontsize=7)
        ax.set_xticks(range(len(cols)), [f"x{f:g}\n{t:g}s" for f, t in cols],
                      fontsize=6)
        ax.set_title(f"{arm}: max |joint error| from 10 s after the change",
                     fontsize=9)
    fig.colorbar(image, ax=list(axes), label="rad (blank: lost or failed)")
    fig.savefig(path, dpi=110, bbox_inches="tight")

"""Checks that span sections (a source inside the domain, ...). Each returns Problems."""
from ember_bake.scene.schema import Problem


def run(scene) -> list:
    problems = []
    lower, upper = scene.grid.origin, scene.grid.upper
    for index, source in enumerate(scene.flame.sources):
        for axis in range(scene.dimension):
            if not lower[axis] <= source.center[axis] <= upper[axis]:
                problems.append(Problem(
                    f"flame.sources[{index}].center",
                    f"{list(source.center[:scene.dimension])} m lies outside the domain "
                    f"{[round(v, 6) for v in lower[:scene.dimension]]}.."
                    f"{[round(v, 6) for v in upper[:scene.dimension]]} m"))
                break
    flame = scene.flame
    if flame.model == "sph" and flame.get("reaction") == "oxygen_limited":
        # the oxygen is the air grid's (its burnt fraction), met in the cells the gas burns in
        if scene.air.model != "grid":
            problems.append(Problem("flame.reaction", f"'oxygen_limited' takes its oxygen from the air grid, but "
                                                      f"air.model is {scene.air.model!r}; use air.model: grid or "
                                                      "flame.reaction: premixed"))
        if flame.get("heat_transfer") != "direct":
            problems.append(Problem("flame.reaction", f"'oxygen_limited' burns the fuel in the air's cells, but "
                                                      f"flame.heat_transfer is {flame.get('heat_transfer')!r}; "
                                                      "use heat_transfer: direct or flame.reaction: premixed"))
    if flame.model == "sph" and flame.get("dispersion") and scene.air.model != "grid":
        problems.append(Problem("flame.dispersion", f"the gas walks with the air grid's eddies, but air.model is "
                                                    f"{scene.air.model!r}; use air.model: grid or dispersion: false"))
    # Ember birth times are scene times: nothing can be born before the simulation starts (the pre-roll's start).
    earliest = 0.0 - scene.preroll_time  # not -0.0 in the message
    birth = scene.embers.birth
    times = [("embers.birth.start", birth.start), ("embers.birth.end", birth.end)]
    times += [(f"embers.explicit[{index}].birth_time", ember.birth_time)
              for index, ember in enumerate(scene.embers.explicit)]
    for key, value in times:
        if value is not None and value < earliest - 1e-9:
            problems.append(Problem(key, f"{value:g} s is before the simulation starts, at scene time "
                                         f"{earliest:g} s (scene.preroll {scene.scene.preroll:g} s, "
                                         f"{scene.preroll_frames} frames); raise scene.preroll or give a time "
                                         f">= {earliest:g} s"))
    template = scene.output.vdb
    frame_count = scene.scene.frame_end - scene.scene.frame_start + 1
    if template and frame_count > 1:
        from ember_bake.io.paths import has_frame_token

        if not has_frame_token(template):
            problems.append(Problem("output.vdb", f"{template!r} has no frame token ($F4 or ####): every frame "
                                                  "would overwrite the last"))
    from ember_bake.io.paths import outside_problem

    # Every file the baker writes lies inside the bake directory (the one rule: io.paths.outside_problem).
    for key, value in (("output.vdb", template), ("output.embers", scene.output.embers),
                       ("flame.points_file", scene.flame.get("points_file"))):
        problem = outside_problem(value) if value else None
        if problem is not None:
            problems.append(Problem(key, f"{value!r} {problem}: it must be a relative path inside the bake "
                                         "directory"))
    return problems

"""`startlab view JOB [JOB…]`: a live viser server on 127.0.0.1 with the result page's scene
and GUI toggles (measured ghost, joint torques as arcs, pedal force vectors, play, time)."""

from __future__ import annotations

import time

import numpy as np

from .scene import FPS, GHOST, Figure, Scene, pedal_forces, torque_arcs

EMPTY = np.zeros((1, 2, 3), np.float32)


def serve(figures: list[Figure], port: int) -> None:
    """Serve the scene until interrupted (Ctrl-C)."""
    import viser

    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    server.gui.configure_theme(show_share_button=False)
    scene = Scene(server, figures)
    gui = server.gui
    play = gui.add_checkbox("Play", initial_value=True)
    clock = gui.add_slider(
        "Time (s)", min=0.0, max=scene.duration, step=1.0 / FPS, initial_value=0.0
    )
    speed = gui.add_dropdown("Speed", ("0.1", "0.25", "0.5", "1"), initial_value="1")
    ghosts = [k for k, f in enumerate(figures) if f.colour == GHOST]
    ghost = gui.add_checkbox("Measured ghost", initial_value=True, disabled=not ghosts)
    torques = gui.add_checkbox("Joint torques (arcs)", initial_value=False)
    forces = gui.add_checkbox("Pedal forces (vectors)", initial_value=False)
    arcs = server.scene.add_line_segments("/stage/arcs", EMPTY, (0, 0, 0), line_width=3.0)
    vectors = server.scene.add_line_segments("/stage/forces", EMPTY, (0, 0, 0), line_width=3.0)
    print(f"StartLab viewer: http://127.0.0.1:{server.get_port()}/  (Ctrl-C to stop)")
    t = 0.0
    try:
        while True:
            if play.value:
                t = (t + float(speed.value) / FPS) % max(scene.duration, 1e-9)
                clock.value = t
            else:
                t = float(clock.value)
            scene.show(t)
            for k in ghosts:
                scene.bodies[k].visible = ghost.value
            row = figures[0].at(t)
            points, colours = torque_arcs(row)
            arcs.visible = torques.value and len(points) > 0
            if arcs.visible:
                arcs.points, arcs.colors = points, colours
            f = pedal_forces(row)
            vectors.visible = forces.value and len(f) > 0
            if vectors.visible:
                vectors.points = f
            time.sleep(1.0 / FPS)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()

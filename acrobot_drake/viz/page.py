"""The replay page's controls and traces: what Meshcat's static page lacks.

:func:`decorate` adds to Meshcat's self-contained page (nothing is fetched):

- a control bar under the 3-D view, visible from the start: play/pause,
  restart, a playback speed, a time slider and the simulated time
  (``t = 1.23 s / 5.00 s``), all driving Meshcat's own animation player;
- a trace panel beside the 3-D view: q1, q2 and u against time for every
  controller (the controller's colour; the torque limit as a band), then one
  row per extra per-step signal a controller logs (``fallback``, a mode, ...:
  every one-column signal of ``Trajectory.signals`` except the wall-clock
  ``solve_time``, shown where any controller's is not all zero), each with a
  cursor at the replay's time, and a table of every controller's values there;
- the legend: each controller's name beside its two link shades.

The traces are inline SVG drawn here from the logs; a few lines of script move
the cursors and the readouts from Meshcat's animation time on every frame.
"""

from __future__ import annotations

import html
import json
import math

import numpy as np

from acrobot_drake.loop import Trajectory
from acrobot_drake.results.plots import controller_colour

#: Width of the trace panel, pixels; the 3-D view takes the rest of the window.
PANEL_WIDTH_PX: int = 440
#: Height of the control bar under the 3-D view, pixels.
BAR_HEIGHT_PX: int = 56
#: Each trace's plot area (inside its axes), pixels.
PLOT_WIDTH_PX: int = 360
PLOT_HEIGHT_PX: int = 110
#: Left margin of each plot (tick labels), pixels.
PLOT_LEFT_PX: int = 48
#: Signals never shown as traces (not the controller's behaviour: wall-clock time).
HIDDEN_SIGNALS: frozenset[str] = frozenset({"solve_time"})


def _hex(rgb) -> str:
    return "#{:02x}{:02x}{:02x}".format(*(round(255 * c) for c in rgb))


def extra_signals(trajectories: dict[str, Trajectory]) -> list[str]:
    """The per-step signals the page shows besides q1, q2 and u: every
    one-column signal with one value per step, not in ``HIDDEN_SIGNALS``, that
    some controller logs with a value other than zero (in first-seen order)."""
    names = []
    for tr in trajectories.values():
        for name, values in tr.signals.items():
            values = np.asarray(values)
            if name in HIDDEN_SIGNALS or name in names or values.ndim != 1 or values.size != tr.t.size:
                continue
            if any(
                np.any(np.asarray(other.signals.get(name, [0.0]), dtype=float) != 0.0)
                for other in trajectories.values()
            ):
                names.append(name)
    return names


def _series(trajectories: dict[str, Trajectory]) -> list[tuple[str, str, str, dict]]:
    """(key, title, unit, controller -> (t, y)) of every trace row."""
    rows = [("q1", "q1, link 1 from upright", "rad", 0), ("q2", "q2, elbow", "rad", 2)]
    out = []
    for key, title, unit, column in rows:
        out.append((key, title, unit, {n: (tr.t, tr.x[:, column]) for n, tr in trajectories.items()}))
    out.append(("u", "u, elbow torque", "N·m", {n: (tr.t, tr.u) for n, tr in trajectories.items()}))
    for name in extra_signals(trajectories):
        data = {
            n: (tr.t, np.asarray(tr.signals[name], dtype=float)) for n, tr in trajectories.items() if name in tr.signals
        }
        out.append((name, name, "", data))
    return out


def _polylines(t, y, x_of, y_of, *, wraps: bool, step: bool) -> list[str]:
    """SVG point lists of one trace: broken at wraps of more than pi (angles);
    steps held over each period (torques and per-step signals)."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    if step and t.size > 1:
        dt = t[1] - t[0]
        t = np.repeat(t, 2)[1:]
        t = np.append(t, t[-1] + dt)
        y = np.repeat(y, 2)
    pieces = [np.arange(t.size)]
    if wraps:
        cuts = np.nonzero(np.abs(np.diff(y)) > np.pi)[0] + 1
        pieces = np.split(np.arange(t.size), cuts)
    return [" ".join(f"{x_of(t[i]):.1f},{y_of(y[i]):.1f}" for i in piece) for piece in pieces if piece.size > 1]


def _trace_svg(key, title, unit, data, *, end_time, colours, torque_limit) -> str:
    values = np.concatenate([np.asarray(y, dtype=float) for _, y in data.values()] or [np.zeros(1)])
    finite = values[np.isfinite(values)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    if key == "u" and math.isfinite(torque_limit):
        lo, hi = min(lo, -torque_limit), max(hi, torque_limit)
    lo, hi = min(lo, 0.0), max(hi, 0.0)
    if hi - lo < 1e-9:
        lo, hi = lo - 0.5, hi + 0.5
    pad = 0.06 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    top, w, h, left = 18, PLOT_WIDTH_PX, PLOT_HEIGHT_PX, PLOT_LEFT_PX
    width, height = left + w + 8, top + h + 18

    def x_of(t):
        return left + w * (t / end_time if end_time > 0 else 0.0)

    def y_of(v):
        return top + h * (hi - v) / (hi - lo)

    parts = [
        f'<svg class="trace" data-signal="{html.escape(key)}" width="{width}" height="{height}" '
        f'xmlns="http://www.w3.org/2000/svg" font-family="sans-serif" font-size="11">',
        f'<text x="{left}" y="12" font-weight="bold">{html.escape(title)}'
        + (f" ({html.escape(unit)})" if unit else "")
        + "</text>",
        f'<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="#fafafa" stroke="#999"/>',
    ]
    if key == "u" and math.isfinite(torque_limit):
        # The band |u| <= limit, and its edges: where a trace sits on an edge, the motor is saturated.
        y1, y2 = y_of(torque_limit), y_of(-torque_limit)
        parts.append(f'<rect x="{left}" y="{y1:.1f}" width="{w}" height="{y2 - y1:.1f}" fill="#efefef"/>')
        for v in (torque_limit, -torque_limit):
            parts.append(
                f'<line x1="{left}" x2="{left + w}" y1="{y_of(v):.1f}" y2="{y_of(v):.1f}" stroke="#666666" '
                'stroke-dasharray="4 3"/>'
            )
        parts.append(
            f'<text x="{left + w - 2}" y="{y_of(torque_limit) - 2:.1f}" text-anchor="end" fill="#444444">'
            f"limit ±{torque_limit:g}</text>"
        )
    parts.append(f'<line x1="{left}" x2="{left + w}" y1="{y_of(0):.1f}" y2="{y_of(0):.1f}" stroke="#bbb"/>')
    for v in (lo + pad, hi - pad):
        parts.append(f'<text x="{left - 4}" y="{y_of(v) + 4:.1f}" text-anchor="end">{v:.3g}</text>')
    for second in range(int(math.floor(end_time)) + 1):
        x = x_of(second)
        parts.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{top + h}" y2="{top + h + 4}" stroke="#999"/>')
        parts.append(f'<text x="{x:.1f}" y="{top + h + 15}" text-anchor="middle">{second}</text>')
    parts.append(f'<text x="{left + w}" y="12" text-anchor="end" fill="#666">against t (s)</text>')
    wraps = key in ("q1", "q2")
    for name, (t, y) in data.items():
        for points in _polylines(t, y, x_of, y_of, wraps=wraps, step=not wraps):
            parts.append(f'<polyline fill="none" stroke="{colours[name]}" stroke-width="1.6" points="{points}"/>')
    parts.append(
        f'<line class="cursor" x1="{left}" x2="{left}" y1="{top}" y2="{top + h}" stroke="#d00000" stroke-width="2"/>'
    )
    parts.append("</svg>")
    return "".join(parts)


def decorate(
    static_html: str, trajectories: dict[str, Trajectory], *, end_time: float, torque_limit: float = math.inf
) -> str:
    """Meshcat's static page with the control bar, the traces and the legend (see the module).

    Args:
        static_html: ``Meshcat.StaticHtml()`` of the recorded replay.
        trajectories: the replayed logs (controller name -> run), in row order.
        end_time: the replay's last instant, s (the time axis' end).
        torque_limit: N*m, drawn as a band on the torque trace (none if infinite).

    Raises:
        ValueError: the page has no ``</body>`` to insert before.
    """
    if "</body>" not in static_html:
        raise ValueError("not an HTML page: no </body>")
    names = list(trajectories)
    colours = {n: _hex(controller_colour(n, i)) for i, n in enumerate(names)}
    from acrobot_drake.viz.replay import link_shades

    shades = {n: tuple(_hex(s) for s in link_shades(n, i)) for i, n in enumerate(names)}
    series = _series(trajectories)
    svgs = "".join(_trace_svg(*row, end_time=end_time, colours=colours, torque_limit=torque_limit) for row in series)
    keys = [row[0] for row in series]
    header = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    body = "".join(
        f'<tr><td><span class="chip" style="background:{shades[n][0]}"></span>'
        f'<span class="chip" style="background:{shades[n][1]}"></span>'
        f'<b style="color:{colours[n]}">{html.escape(n)}</b></td>'
        + "".join(f'<td class="value" data-row="{html.escape(n)}" data-signal="{html.escape(k)}">–</td>' for k in keys)
        + "</tr>"
        for n in names
    )
    data = {
        "end": end_time,
        "left": PLOT_LEFT_PX,
        "width": PLOT_WIDTH_PX,
        "rows": {
            n: {
                "dt": float(tr.t[1] - tr.t[0]) if tr.t.size > 1 else 1.0,
                "values": {
                    key: [round(float(v), 4) for v in np.asarray(d[n][1], dtype=float)]
                    for key, _, _, d in series
                    if n in d
                },
            }
            for n, tr in trajectories.items()
        },
    }
    panel = f"""
<style>
  #meshcat-pane {{ width: calc(100vw - {PANEL_WIDTH_PX}px) !important;
                   height: calc(100vh - {BAR_HEIGHT_PX}px) !important; }}
  #acrobot-bar {{ position: fixed; left: 0; bottom: 0; width: calc(100vw - {PANEL_WIDTH_PX}px);
    height: {BAR_HEIGHT_PX}px; box-sizing: border-box; padding: 0 12px; display: flex; align-items: center;
    gap: 8px; background: #20242b; color: #fff; font: 16px sans-serif; z-index: 20; }}
  #acrobot-bar button {{ font: bold 16px sans-serif; padding: 6px 8px; border-radius: 4px; border: 0;
    background: #3d6fd6; color: #fff; cursor: pointer; min-width: 64px; }}
  #acrobot-bar input[type=range] {{ flex: 1; min-width: 60px; }}
  #acrobot-time {{ font: bold 17px monospace; white-space: nowrap; }}
  #acrobot-traces {{ position: fixed; right: 0; top: 0; width: {PANEL_WIDTH_PX}px; height: 100vh;
    overflow-y: auto; box-sizing: border-box; padding: 6px 8px; background: #fff; border-left: 1px solid #ccc;
    font: 12px sans-serif; z-index: 20; }}
  #acrobot-traces table {{ border-collapse: collapse; margin-bottom: 4px; }}
  #acrobot-traces td, #acrobot-traces th {{ padding: 1px 5px; text-align: right; }}
  #acrobot-traces td:first-child {{ text-align: left; white-space: nowrap; }}
  .chip {{ display: inline-block; width: 10px; height: 12px; margin-right: 1px; vertical-align: middle; }}
  .dg.ac {{ right: {PANEL_WIDTH_PX}px !important; }}
</style>
<div id="acrobot-bar">
  <button id="acrobot-play" type="button">Pause</button>
  <button id="acrobot-restart" type="button">Restart</button>
  <select id="acrobot-speed" title="playback speed">
    <option value="0.25">0.25×</option><option value="0.5">0.5×</option>
    <option value="1" selected>1×</option><option value="2">2×</option>
  </select>
  <input id="acrobot-slider" type="range" min="0" max="{end_time:.6g}" step="0.001" value="0">
  <span id="acrobot-time">t = 0.00 s / {end_time:.2f} s</span>
</div>
<div id="acrobot-traces">
  <div style="font-weight:bold; margin-bottom:3px">At the cursor (simulated time); link 1 / link 2 shades</div>
  <table><tr><th></th>{header}</tr>{body}</table>
  {svgs}
</div>
<script id="acrobot-data" type="application/json">{json.dumps(data, separators=(",", ":"))}</script>
<script>
(function () {{
  const data = JSON.parse(document.getElementById("acrobot-data").textContent);
  const play = document.getElementById("acrobot-play");
  const slider = document.getElementById("acrobot-slider");
  const readout = document.getElementById("acrobot-time");
  const cursors = Array.from(document.querySelectorAll("#acrobot-traces line.cursor"));
  const cells = Array.from(document.querySelectorAll("#acrobot-traces td.value"));
  let dragging = false;
  function animator() {{ return (typeof viewer !== "undefined" && viewer.animator) ? viewer.animator : null; }}
  function atEnd(a) {{ return a.time >= data.end - 1e-3; }}
  play.addEventListener("click", function () {{
    const a = animator(); if (!a) return;
    if (a.playing) {{ a.pause(); }} else {{ if (atEnd(a)) a.reset(); a.play(); }}
  }});
  document.getElementById("acrobot-restart").addEventListener("click", function () {{
    const a = animator(); if (!a) return; a.reset(); a.play();
  }});
  document.getElementById("acrobot-speed").addEventListener("change", function (e) {{
    const a = animator(); if (a) a.mixer.timeScale = parseFloat(e.target.value);
  }});
  slider.addEventListener("input", function () {{
    const a = animator(); if (!a) return; dragging = true;
    const t = parseFloat(slider.value); a.seek(t); a.display_progress(t);
  }});
  slider.addEventListener("change", function () {{ dragging = false; }});
  function tick() {{
    const a = animator();
    const t = a ? Math.min(a.time || 0, data.end) : 0;
    readout.textContent = "t = " + t.toFixed(2) + " s / " + data.end.toFixed(2) + " s";
    if (!dragging) slider.value = t;
    play.textContent = (a && a.playing) ? "Pause" : "Play";
    const x = data.left + data.width * (data.end > 0 ? t / data.end : 0);
    for (const c of cursors) {{ c.setAttribute("x1", x); c.setAttribute("x2", x); }}
    for (const cell of cells) {{
      const row = data.rows[cell.dataset.row]; const v = row && row.values[cell.dataset.signal];
      if (!v) continue;
      const k = Math.max(0, Math.min(v.length - 1, Math.floor(t / row.dt + 1e-9)));
      cell.textContent = v[k].toFixed(2);
    }}
    requestAnimationFrame(tick);
  }}
  window.addEventListener("load", function () {{ window.dispatchEvent(new Event("resize")); }});
  requestAnimationFrame(tick);
}})();
</script>
"""
    i = static_html.rindex("</body>")
    return static_html[:i] + panel + static_html[i:]

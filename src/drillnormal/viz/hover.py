"""Target ids on hover in a static page: a JSON table of the drawn targets and the script that
shows it.

:func:`hover_html` gives two ``<script>`` elements to add to a meshcat page
(:func:`~drillnormal.viz.render.scene_page` adds them before ``</body>``):

- ``<script type="application/json" id="drillnormal-targets">``: one row per drawn target, its
  meshcat node path (``/meshcat/targets/<name>``), id, status and figures. The JSON is escaped
  so that no ``<``, ``>`` or ``&`` appears in the page: an id read from a user's file cannot
  close the element or start markup.
- :data:`HOVER_JS`: the script that shows the rows of the targets under the pointer.

The page needs nothing from the network: the script uses three.js as meshcat's bundled viewer
exports it (``MeshCat.THREE``) and the page's global ``viewer`` (``MeshCat.Viewer``: its
``scene_tree``, ``camera`` and ``renderer.domElement``). Without them (another meshcat build)
the page works as before, without tooltips.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

__all__ = [
    "HOVER_JS",
    "TABLE_ID",
    "TIP_ID",
    "TargetLabel",
    "hover_html",
    "hover_table",
    "target_label",
]

TABLE_ID = "drillnormal-targets"  #: id of the JSON table's ``<script>`` element
TIP_ID = "drillnormal-tip"  #: id of the tooltip ``<div>`` the script adds


@dataclass(frozen=True)
class TargetLabel:
    """What the tooltip of one drawn target says.

    Attributes:
        path: the target's meshcat node (absolute, e.g. ``/meshcat/targets/H0101``).
        id: the program's id.
        status: its status code.
        theta_deg: the measured declination before correction [deg] (``None``: no normal).
        deflection_um: the planned deflection under the thrust [µm] (``None``: not planned).
        clearance_mm: the planned smallest clearance [mm] (``None``: not planned).
    """

    path: str
    id: str
    status: str
    theta_deg: float | None = None
    deflection_um: float | None = None
    clearance_mm: float | None = None


def _finite(value: float | None, scale: float) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value) * scale


def target_label(
    path: str,
    id: str,
    status: str,
    theta: float | None = None,
    deflection: float | None = None,
    clearance: float | None = None,
) -> TargetLabel:
    """The label of a target from SI figures (``theta`` [rad], ``deflection``, ``clearance``
    [m]); a missing or non-finite figure is ``None``."""
    return TargetLabel(
        path,
        str(id),
        str(status),
        _finite(theta, 180.0 / math.pi),
        _finite(deflection, 1e6),
        _finite(clearance, 1e3),
    )


def hover_table(labels: Sequence[TargetLabel]) -> str:
    """The labels as the page's JSON text, safe inside a ``<script>`` element: ``<``, ``>``,
    ``&`` (and every non-ASCII character) written as ``\\uXXXX`` escapes."""
    text = json.dumps([asdict(label) for label in labels], ensure_ascii=True, allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def hover_html(labels: Sequence[TargetLabel]) -> str:
    """The table and :data:`HOVER_JS`, to add to a meshcat page ("" without labels)."""
    if not labels:
        return ""
    return (
        f'<script type="application/json" id="{TABLE_ID}">{hover_table(labels)}</script>\n'
        f"<script>{HOVER_JS}</script>\n"
    )


#: The tooltip script. On ``pointermove`` over the viewer's canvas it casts a ray from the
#: camera through the pointer (three.js ``Raycaster``) against the target nodes of the table
#: only (looked up by their meshcat paths in ``viewer.scene_tree``, hidden ones skipped) and
#: takes the nearest marker sphere the ray meets (with any that coincide with it: targets at
#: one point), else the nearest of the targets' translucent discs and thin arrows; when it
#: meets none, the target whose marker is nearest the pointer on screen, within ``PICK_PX``
#: pixels (a far-away marker is a few pixels wide). Their rows are shown in a small box beside
#: the pointer (built with ``textContent``: no markup from the table is ever parsed). The box
#: hides when the pointer leaves the targets or the canvas, or while a button is held.
HOVER_JS = """
(function () {
  "use strict";
  var THREE = window.MeshCat && window.MeshCat.THREE;
  var table = document.getElementById("__TABLE_ID__");
  if (!THREE || !THREE.Raycaster || typeof viewer === "undefined" || !viewer.renderer || !table) {
    return;  // not meshcat's bundled viewer: no tooltips
  }
  var rows = JSON.parse(table.textContent);
  var canvas = viewer.renderer.domElement;
  var raycaster = new THREE.Raycaster();
  var PICK_PX = 6;  // screen tolerance [px] when the ray meets no target
  var SAME_M = 0.001;  // markers met within this distance of the nearest coincide [m]
  var tip = document.createElement("div");
  tip.id = "__TIP_ID__";
  tip.style.cssText = "position:fixed;display:none;pointer-events:none;z-index:20;" +
    "padding:4px 7px;background:rgba(255,255,255,0.92);color:#111;font:12px sans-serif;" +
    "border-radius:3px;box-shadow:0 1px 3px rgba(0,0,0,0.4)";
  document.body.appendChild(tip);

  function nodeAt(path) {  // the three.js object of a meshcat path, if it exists
    var node = viewer.scene_tree;
    var parts = path.split("/").filter(Boolean);
    for (var i = 0; node && i < parts.length; i++) node = node.children[parts[i]];
    return node ? node.object : null;
  }
  function shown(object) {
    for (; object; object = object.parent) if (!object.visible) return false;
    return true;
  }
  function figure(value, digits, unit) {
    return value === null ? null : value.toFixed(digits) + unit;
  }
  function lines(row) {  // [label, text] of each figure the row has
    return [
      ["status", row.status],
      ["\\u03b8", figure(row.theta_deg, 2, "\\u00b0")],
      ["deflection", figure(row.deflection_um, 1, " \\u00b5m")],
      ["clearance", figure(row.clearance_mm, 1, " mm")]
    ].filter(function (line) { return line[1] !== null; });
  }
  function ownerOf(object, owners) {  // the row of a hit object, and whether it is a marker
    var marker = false;
    for (; object && !owners.has(object); object = object.parent) {
      if (object.name === "marker") marker = true;
    }
    return object ? {row: owners.get(object), marker: marker} : null;
  }
  function pick(x, y, width, height) {  // the rows of the targets under the pointer
    var objects = [], owners = new Map();
    rows.forEach(function (row) {
      var object = nodeAt(row.path);
      if (object && shown(object)) { objects.push(object); owners.set(object, row); }
    });
    raycaster.setFromCamera(new THREE.Vector2(2 * x / width - 1, 1 - 2 * y / height),
                            viewer.camera);
    var hits = raycaster.intersectObjects(objects, true);  // nearest first
    var markers = [], at = Infinity, first = null;
    for (var i = 0; i < hits.length; i++) {
      var found = shown(hits[i].object) && ownerOf(hits[i].object, owners);
      if (!found) continue;
      first = first || found.row;
      // the nearest marker, and those that coincide with it (targets at one point)
      if (found.marker && hits[i].distance - at < SAME_M && markers.indexOf(found.row) < 0) {
        at = Math.min(at, hits[i].distance);
        markers.push(found.row);
      }
    }
    if (markers.length) return markers;
    if (first) return [first];
    var best = [], nearest = PICK_PX, p = new THREE.Vector3();
    objects.forEach(function (object) {
      (object.getObjectByName("marker") || object).getWorldPosition(p).project(viewer.camera);
      if (Math.abs(p.z) > 1) return;  // behind the camera or beyond its range
      var d = Math.hypot((p.x + 1) / 2 * width - x, (1 - p.y) / 2 * height - y);
      if (d < nearest) { nearest = d; best = [owners.get(object)]; }
    });
    return best;
  }
  function show(picked, event) {
    tip.replaceChildren();
    picked.forEach(function (row, k) {
      var head = document.createElement("div");
      head.style.fontWeight = "bold";
      if (k) head.style.cssText += ";border-top:1px solid #999;margin-top:3px;padding-top:3px";
      head.textContent = row.id;
      tip.appendChild(head);
      lines(row).forEach(function (line) {
        var div = document.createElement("div");
        div.textContent = line[0] + " " + line[1];
        tip.appendChild(div);
      });
    });
    tip.style.display = "block";
    var x = event.clientX + 14, y = event.clientY + 14;
    if (x + tip.offsetWidth > window.innerWidth) x = event.clientX - 14 - tip.offsetWidth;
    if (y + tip.offsetHeight > window.innerHeight) y = event.clientY - 14 - tip.offsetHeight;
    tip.style.left = Math.max(0, x) + "px";
    tip.style.top = Math.max(0, y) + "px";
  }
  function hide() { tip.style.display = "none"; }

  canvas.addEventListener("pointermove", function (event) {
    if (event.buttons) return hide();
    var rect = canvas.getBoundingClientRect();
    var picked = pick(event.clientX - rect.left, event.clientY - rect.top, rect.width, rect.height);
    if (picked.length) show(picked, event); else hide();
  });
  canvas.addEventListener("pointerleave", hide);
})();
""".replace("__TABLE_ID__", TABLE_ID).replace("__TIP_ID__", TIP_ID)

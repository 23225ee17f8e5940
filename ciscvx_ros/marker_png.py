"""A ``visualization_msgs/MarkerArray`` drawn with matplotlib into a PNG: what RViz shows, seen
from the side (world x to the right, z up, y dropped), for a person to look at where there is
no RViz. Only what the markers carry is drawn (their points, colours and widths), so the picture
shows exactly the messages: ``LINE_STRIP``, ``LINE_LIST``, ``ARROW`` (from ``points``),
``SPHERE_LIST`` and ``POINTS``; a ``DELETEALL`` or ``DELETE`` marker is skipped and other types
are ignored. The pose of every marker is the identity (as :mod:`.convert.markers` writes them).
"""
from visualization_msgs.msg import Marker

#: Marker widths (m) are drawn at this many points per metre of line width.
POINTS_PER_M = 250.0


def _xz(points):
    return [p.x for p in points], [p.z for p in points]


def _color(marker, k=None):
    c = marker.colors[k] if k is not None and len(marker.colors) > k else marker.color
    return (c.r, c.g, c.b, c.a)


def draw(ax, markers):
    """Draw ``markers`` (a MarkerArray) on the matplotlib axes ``ax``; returns how many markers
    were drawn."""
    drawn = 0
    for m in markers.markers:
        if m.action != Marker.ADD or not m.points:
            continue
        width = max(0.5, m.scale.x * POINTS_PER_M)
        x, z = _xz(m.points)
        label = m.ns if m.id == 0 or m.type != Marker.ARROW else None
        if m.type == Marker.LINE_STRIP:
            ax.plot(x, z, color=_color(m), linewidth=width, solid_capstyle='round', label=label)
        elif m.type == Marker.LINE_LIST:
            for k in range(0, len(x) - 1, 2):
                ax.plot(x[k:k + 2], z[k:k + 2], color=_color(m, k), linewidth=width,
                        solid_capstyle='round', label=label if k == 0 else None)
        elif m.type == Marker.ARROW and len(m.points) >= 2:
            ax.annotate('', xy=(x[1], z[1]), xytext=(x[0], z[0]),
                        arrowprops=dict(arrowstyle='-|>', color=_color(m), linewidth=width * 0.6,
                                        shrinkA=0, shrinkB=0, mutation_scale=10))
            ax.plot([], [], color=_color(m), linewidth=width * 0.6, label=m.ns)   # legend entry
        elif m.type in (Marker.SPHERE_LIST, Marker.POINTS):
            colors = [_color(m, k) for k in range(len(x))]
            ax.scatter(x, z, s=(m.scale.x * POINTS_PER_M) ** 2, c=colors, zorder=5,
                       label=label)
        else:
            continue
        drawn += 1
    return drawn


def render_png(markers, path, title=None, height=4.5, dpi=110):
    """Write ``markers`` as a PNG at ``path``, ``height`` inches tall, as wide as the markers'
    extent needs at equal x and z scales; returns ``path``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    pts = [(p.x, p.z) for m in markers.markers if m.action == Marker.ADD for p in m.points]
    if pts:
        xs, zs = zip(*pts)
        pad = 0.05 * max(max(xs) - min(xs), max(zs) - min(zs), 0.1)
        xlim, zlim = (min(xs) - pad, max(xs) + pad), (min(zs) - pad, max(zs) + pad)
    else:
        xlim = zlim = (-1.0, 1.0)
    ratio = (xlim[1] - xlim[0]) / (zlim[1] - zlim[0])
    width = min(16.0, max(3.0, 0.85 * height * ratio) + 2.6)     # + the legend on the right
    fig, ax = plt.subplots(figsize=(width, height), dpi=dpi)
    try:
        draw(ax, markers)
        ax.set_xlim(*xlim)
        ax.set_ylim(*zlim)
        ax.set_aspect('equal', adjustable='box')
        ax.set_xlabel('x [m]')
        ax.set_ylabel('z [m]')
        frames = sorted({m.header.frame_id for m in markers.markers if m.header.frame_id})
        ax.set_title((title + ' — ' if title else '') + 'markers in frame '
                     + (', '.join(frames) or '?'), fontsize=10)
        handles, labels = ax.get_legend_handles_labels()
        seen = {}
        for h, lab in zip(handles, labels):
            seen.setdefault(lab, h)
        if seen:
            ax.legend(list(seen.values()), list(seen), fontsize=8, loc='upper left',
                      bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, frameon=False)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        fig.tight_layout()
        fig.savefig(path, bbox_inches='tight')
    finally:
        plt.close(fig)
    return path

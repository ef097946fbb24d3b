"""Helpers the drawing-import tests share: a DXF saved into the test's folder, and an import's
holes as sorted (x, y, size) rows."""


def _save(doc, tmp_path, name="d.dxf"):
    p = tmp_path / name
    doc.saveas(p)
    return str(p)


def _holes(res):
    return sorted((round(h.x_mm, 3), round(h.y_mm, 3), h.size) for h in res.panel.holes)

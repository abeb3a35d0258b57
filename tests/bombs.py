"""Hostile map files and sheets, as the security issue measured them (item 5).

Each builder returns the bytes of a small file that costs a naive reader far more memory or
time than its size: YAML anchors referenced many times, an XLSX whose one cell sits at
XFD5000, and an XLSX whose worksheet inflates a few hundred KB into hundreds of MB.
`benchmarks/map_bombs.py` times them; the tests post them.
"""

from __future__ import annotations

import io
import zipfile

SHEET_HEADER = ["floor", "from", "to", "dx", "dy", "orientation"]


def yaml_anchor_bomb(landmarks: int = 2000, references: int = 1500) -> bytes:
    """One floor's landmark list anchored once and aliased by `references` more floors.

    Expanded, it is `landmarks * (references + 1)` landmarks (3 million by default).
    """
    items = ",".join(f"{{id: {k}, x: 0, y: 0}}" for k in range(landmarks))
    lines = ["name: bomb", "floors:", f"- {{number: 0, landmarks: &L [{items}]}}"]
    lines += [f"- {{number: {k}, landmarks: *L}}" for k in range(1, references + 1)]
    return ("\n".join(lines) + "\n").encode()


def xlsx_far_cell(row: int = 5000, column: str = "XFD", title: str = "Floor 2") -> bytes:
    """A measurement sheet with its header and one more cell at `column``row` (XFD = 16384)."""
    import openpyxl

    book = openpyxl.Workbook()
    sheet = book.active
    sheet.title = title
    sheet.append(SHEET_HEADER)
    sheet[f"{column}{row}"] = 1
    out = io.BytesIO()
    book.save(out)
    return out.getvalue()


def xlsx_zip_bomb(rows: int = 1_000_000, title: str = "Floor 2") -> bytes:
    """A valid XLSX whose worksheet holds `rows` identical rows (about 80 bytes each).

    The rows omit their `r` attribute, so the XML repeats exactly and deflates about 1000:1:
    a million rows are some 80 MB of XML in about 300 KB of file.
    """
    import openpyxl

    book = openpyxl.Workbook()
    book.active.title = title
    template = io.BytesIO()
    book.save(template)
    header = "".join(f'<c t="inlineStr"><is><t>{name}</t></is></c>' for name in SHEET_HEADER)
    row = "<row>" + "<c><v>2</v></c>" * 3 + "<c><v>1</v></c>" * 2 + "<c/></row>"
    out = io.BytesIO()
    with (
        zipfile.ZipFile(io.BytesIO(template.getvalue())) as source,
        zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED, compresslevel=9) as bomb,
    ):
        for item in source.infolist():
            if item.filename != "xl/worksheets/sheet1.xml":
                bomb.writestr(item, source.read(item.filename))
                continue
            with bomb.open("xl/worksheets/sheet1.xml", "w", force_zip64=True) as sheet:
                sheet.write(
                    b'<?xml version="1.0" encoding="UTF-8"?>'
                    b'<worksheet xmlns="http://schemas.openxmlformats.org/spreadsheetml/2006/main">'
                    b"<sheetData><row>" + header.encode() + b"</row>"
                )
                chunk = (row * 10_000).encode()
                for _ in range(rows // 10_000):
                    sheet.write(chunk)
                sheet.write(b"</sheetData></worksheet>")
    return out.getvalue()

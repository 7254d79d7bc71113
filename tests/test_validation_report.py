"""The report blocks render to Markdown and to self-contained HTML."""

import base64

from sumo_rlcf.eval.report import Report


def test_report_renders_checks_tables_and_embedded_figures(tmp_path):
    png = tmp_path / "f.png"
    png.write_bytes(b"\x89PNG\r\n\x1a\n" + b"0" * 20)
    r = Report("t")
    r.heading("5.1 section")
    r.text("a `code` <b>")
    r.table(["a", "max |G|"], [[1.23456, "x|y"]])
    r.figure(png, "caption")
    r.check("first", True, "ok", "Fig. A")
    r.check("second", False, "bad")
    r.check("third", None, "skipped: no data")
    md, html_path = r.write(tmp_path)
    md_text, html = md.read_text(), html_path.read_text()
    assert "| PASS | first | ok | Fig. A |" in md_text and "| FAIL | second | bad |  |" in md_text
    assert "| a | max /G/ |\n|---|---|\n| 1.235 | x/y |" in md_text  # a pipe in a header or cell would split it
    assert "SKIPPED" in md_text and "![caption](f.png)" in md_text and "1.235" in md_text
    assert "&lt;b&gt;" in html and "<code>code</code>" in html
    assert base64.b64encode(png.read_bytes()).decode() in html
    assert "<span class='FAIL'>FAIL</span>" in html

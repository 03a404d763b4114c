"""The FMU documentation page (documentation/index.html) is rendered by markdown-it-py."""

from __future__ import annotations

from crane_cosim.fmus.build import markdown_to_html
from lxml import html

PAGE = """# Plant

Trolley `x_t` in m & <b>bold</b> text.

| name | vr | unit |
| --- | --- | --- |
| `x_t` | 100 | m |
| `vx_t` | 102 | m/s |

- one
- two

```
a < b
```
"""


def test_page_is_html_with_the_table_lists_and_escaped_text() -> None:
    doc = html.fromstring(markdown_to_html(PAGE, "Plant <1>").encode())
    assert doc.findtext("head/title") == "Plant <1>"
    assert doc.findtext(".//h1") == "Plant"
    rows = [[c.text_content() for c in tr] for tr in doc.iter("tr")]
    assert rows == [["name", "vr", "unit"], ["x_t", "100", "m"], ["vx_t", "102", "m/s"]]
    assert [li.text for li in doc.iter("li")] == ["one", "two"]
    assert doc.findtext(".//pre/code") == "a < b\n"
    para = doc.find(".//p")
    assert para.find("b") is None and "<b>bold</b>" in para.text_content()  # raw HTML escaped
    assert para.find("code").text == "x_t"

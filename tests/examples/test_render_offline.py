"""tools/render_page.py writes pages that read the same offline: formulas as MathML (no
MathJax from a CDN), figures embedded, nothing fetched from elsewhere.

A small page with every kind of formula the project's pages use (inline, display, a
numbered equation, TeX in a figure caption and in a Markdown output of a cell), one
figure and a ``dem.run`` progress bar is rendered, then opened in headless Chromium with the network off
(offline_html.load_in_chromium). The stirred-column page gets the same browser check in
test_stirred_column_page.py.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

from offline_html import chromium, load_in_chromium, raw_tex, remote_references

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("render_page_offline", ROOT / "tools" / "render_page.py")
rp = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = rp
_spec.loader.exec_module(rp)

PAGE = r"""---
title: "Formulas offline"
---

The surface velocity is $v = v_{\rm lin} + \omega \times (x - c)$, with $\tfrac57 v_0$
and $g = 9.81$; a price of $5 and $6 is not a formula, nor is `$HOME` in code.

$$
M = \frac{s_0^2 - s^2}{s_0^2 - s_r^2},\qquad s_r^2 = \frac{p(1-p)}{\bar n},
$$ {#eq-lacey}

@eq-lacey is numbered, and a display without a number follows:

$$W = C\,\rho_b \sqrt{g}\,(D_0 - k d)^{5/2}$$

```{python}
#| label: fig-line
#| fig-cap: "A line, $y = 2x$, drawn by matplotlib."
import matplotlib.pyplot as plt
plt.plot([0, 1], [0, 2])
plt.show()
```

```{python}
#| label: bar
import numpy as np
from peclet import dem
s = dem.Simulation(1)
s.set_positions(np.zeros((1, 3)))
dem.run(s, 10, 1e-3, every=5)    # a progress widget where ipywidgets is installed, else text
```

```{python}
#| label: read
from IPython.display import Markdown
Markdown("The slope is $%d$ and $\\lambda = D / (4 \\mu_w K)$." % 2)
```
"""


def test_formulas_become_mathml_and_code_keeps_its_dollars():
    f = rp._Formulas()
    text = f.take("a $x_1$ b $$\\frac{1}{2} \\tag{3}$$ c `$x$` d $5 and $6 e \\$7\n```\n$y$\n```\n")
    body = f.put_back("<p>" + text + "</p>")
    assert body.count("<math") == 2 and '<span class="page-eq-number">(3)</span>' in body
    assert "`$x$`" in body and "$5 and $6" in body and "\\$7" in body and "\n$y$\n" in body
    assert 'display="block"' in body and 'display="inline"' in body


def test_a_formula_inside_a_tag_becomes_its_tex():
    f = rp._Formulas()
    text = f.take("## About $x^2$")
    body = f.put_back(f'<h2 id="{text}">{text}</h2>')
    assert body.startswith('<h2 id="## About x^2">') and body.count("<math") == 1


def test_a_formula_the_converter_cannot_read_is_an_error():
    with pytest.raises(rp.PageError, match="cannot convert the formula"):
        rp._Formulas().take("$\\frac{1}{$ and $x$")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("offline")
    qmd = out / "page.qmd"
    qmd.write_text(PAGE, encoding="utf-8")
    res = rp.render(qmd, out, timeout=300, echo=False)
    assert res["errors"] == []
    return res["html"]


@pytest.mark.slow
def test_the_html_fetches_nothing_from_elsewhere(rendered):
    html = rendered.read_text(encoding="utf-8")
    assert remote_references(html) == []
    assert "mathjax" not in html.lower() and "require.js" not in html and "require.min.js" not in html
    assert "widget-view" not in html and "html-manager" not in html       # a progress widget is dropped
    # five formulas in the text, one in the caption, two in the cell's Markdown output
    assert html.count("<math") == 8


@pytest.mark.slow
@pytest.mark.skipif(chromium() is None, reason="chromium is not installed (apt-get install chromium; .ci/run does)")
def test_chromium_offline_shows_mathml_and_images(rendered):
    seen = load_in_chromium(rendered)
    assert seen["mathml"], "the browser did not take the formulas as MathML"
    assert seen["formulas"] == 8 and seen["formulas_laid_out"] == 8
    assert seen["figures"] == [1], seen["figures"]
    figures = [i for i in seen["images"] if i["figure"]]
    assert len(figures) == 1 and figures[0]["complete"] and figures[0]["width"] > 100
    assert figures[0]["src"].startswith("data:image/png;base64,")
    assert raw_tex(seen["text"]) == []
    assert [r for r in seen["requests"] if not r.startswith(("file:", "data:"))] == []

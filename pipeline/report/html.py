"""``artifacts/report.html``: the same Markdown as ``report.md``, rendered by markdown-it-py.

Self-contained: every figure is inlined as its PNG, re-encoded with an adaptive
palette (:func:`_light_png`; the SVGs are 2 MB together), or as its SVG (a
``data:image/svg+xml`` URI, so matplotlib's ids cannot collide between figures)
when there is no PNG; the style sheet and the small sorting script are inline, and
nothing is fetched from the network. Added to the plain rendering: a table of
contents, an anchor on every ledger row (``#claim-C05a``) with every mention
of a claim id linked to it, sortable tables (click a header), verdict cells
coloured and carrying the paper's sentence as their tooltip. The
``<!-- volatile -->`` markers of the Markdown survive as HTML comments.

All escaping is markdown-it's; this module builds tokens, never HTML strings
from data, except the fixed page skeleton.
"""
from __future__ import annotations

import base64
import re
from pathlib import Path

from markdown_it import MarkdownIt
from markdown_it.token import Token

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;max-width:74rem;margin:0 auto;padding:1rem 2rem;
line-height:1.45;color:#1b1b1b;background:#fff}
h1{font-size:1.6rem}h2{border-bottom:1px solid #ccc;padding-bottom:.2rem;margin-top:2.2rem}
table{border-collapse:collapse;margin:.6rem 0;font-size:.82rem;display:block;overflow-x:auto;max-width:100%}
th,td{border:1px solid #ccc;padding:.2rem .45rem;vertical-align:top}th{background:#f2f2f2;cursor:pointer;
white-space:nowrap}th.sorted-asc::after{content:" \\25B2"}th.sorted-desc::after{content:" \\25BC"}
td.verdict-reproduced,td.verdict-holds{background:#e3f4e1}td.verdict-not-reproduced,td.verdict-fails{background:#fbe3e1}
td.verdict-not-checkable{background:#eee}tr:target{outline:2px solid #d99a00}
img{max-width:100%;height:auto;display:block;margin:.8rem auto;border:1px solid #eee}
nav.toc{background:#fafafa;border:1px solid #ddd;padding:.4rem 1rem;font-size:.9rem}
nav.toc ul{margin:.2rem 0;padding-left:1.2rem}code{background:#f4f4f4;padding:0 .2rem}
"""

#: Click a header to sort by that column (numbers numerically, text alphabetically); click again to reverse.
JS = """
document.querySelectorAll("table").forEach(function(t){
  var head=t.querySelectorAll("thead th");
  head.forEach(function(th,k){th.addEventListener("click",function(){
    var body=t.tBodies[0];if(!body)return;var rows=Array.prototype.slice.call(body.rows);
    var asc=!th.classList.contains("sorted-asc");
    head.forEach(function(h){h.classList.remove("sorted-asc","sorted-desc")});
    th.classList.add(asc?"sorted-asc":"sorted-desc");
    var key=function(r){var s=(r.cells[k]?r.cells[k].textContent:"").trim();var x=parseFloat(s.replace("%",""));
      return isNaN(x)||!/^[-+]?[0-9.]/.test(s)?[1,s.toLowerCase()]:[0,x]};
    rows.sort(function(a,b){var x=key(a),y=key(b);var c=x[0]-y[0]||(x[1]<y[1]?-1:x[1]>y[1]?1:0);
      return asc?c:-c});
    rows.forEach(function(r){body.appendChild(r)});
  })});
});
"""


MARKERS = ("<!-- volatile -->", "<!-- /volatile -->", "<!-- /copy -->")


def _is_marker(text: str) -> bool:
    """A volatile marker, or a copy marker (``report.copy_of``: ``<!-- copy of case1/fronts.csv -->``)."""
    return text in MARKERS or (text.startswith("<!-- copy of ") and text.endswith(" -->") and "--" not in text[4:-4])


def _keep_markers(tokens: list[Token]) -> list[Token]:
    """The volatile markers of report.md, parsed as paragraphs of text with raw HTML off, become the same
    HTML comments again (fixed strings, so the reference comparison finds them in both files)."""
    out, k = [], 0
    while k < len(tokens):
        t = tokens[k]
        if (t.type == "paragraph_open" and k + 2 < len(tokens) and tokens[k + 1].type == "inline"
                and _is_marker(tokens[k + 1].content.strip()) and tokens[k + 2].type == "paragraph_close"):
            block = Token("html_block", "", 0)
            block.content = tokens[k + 1].content.strip() + "\n"
            out.append(block)
            k += 3
            continue
        out.append(t)
        k += 1
    return out


def _slug(text: str, used: set[str]) -> str:
    base = re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-") or "section"
    s, k = base, 2
    while s in used:
        s, k = f"{base}-{k}", k + 1
    used.add(s)
    return s


def _local_image(src: str, base: Path) -> Path | None:
    if re.match(r"^[a-z]+:", src) or src.startswith("/") or ".." in Path(src).parts:
        return None   # only files of the artifact folder are inlined; nothing remote, nothing outside
    return base / src


def _light_pngs(tokens, base: Path) -> dict[Path, bytes]:
    """``_light_png`` of every PNG the page shows, two at a time in threads (Pillow releases the
    GIL while it quantizes and compresses). Why: 16 figures took 1.5 s one after another, alone at
    the end of a cold run (the report follows every stage); 0.8 s in two threads, the same bytes."""
    from concurrent.futures import ThreadPoolExecutor

    paths = []
    for tok in tokens:
        for child in (tok.children or []) if tok.type == "inline" else []:
            p = _local_image(child.attrGet("src") or "", base) if child.type == "image" else None
            if p is not None and p.suffix == ".png" and p.exists() and p not in paths:
                paths.append(p)
    with ThreadPoolExecutor(max_workers=2) as ex:
        return dict(zip(paths, ex.map(_light_png, paths)))


def _inline_image(src: str, base: Path, light: dict[Path, bytes] | None = None) -> str | None:
    """The figure as a data URI: the SVG beside the PNG when there is one."""
    p = _local_image(src, base)
    if p is None:
        return None
    if p.exists() and p.suffix == ".png":
        data = (light or {}).get(p) or _light_png(p)
        return "data:image/png;base64," + base64.b64encode(data).decode()
    svg = p.with_suffix(".svg")
    if svg.exists():
        return "data:image/svg+xml;base64," + base64.b64encode(svg.read_bytes()).decode()
    return None


#: Colours of the inlined PNG: the figures are line plots on white, so an adaptive palette loses nothing visible.
PNG_COLOURS = 96


def _light_png(p: Path) -> bytes:
    """The PNG re-encoded with an adaptive palette: about a third of the bytes of the 24-bit file (and of the
    SVG, whose paths carry every simulated sample), so the self-contained page stays small. Deterministic:
    no dithering, fixed palette size, no metadata."""
    from io import BytesIO

    from PIL import Image

    with Image.open(p) as im:
        q = im.convert("RGB").quantize(colors=PNG_COLOURS, method=Image.Quantize.MEDIANCUT,
                                       dither=Image.Dither.NONE)
    buf = BytesIO()
    q.save(buf, "PNG", optimize=True)
    return buf.getvalue()


def _link_ids(children: list[Token], pattern: re.Pattern | None) -> list[Token]:
    """Text tokens split so each claim id becomes a link to its ledger row."""
    if pattern is None:
        return children
    out, inside_link = [], 0
    for tok in children:
        if tok.type == "link_open":
            inside_link += 1
        elif tok.type == "link_close":
            inside_link -= 1
        if tok.type != "text" or inside_link or not pattern.search(tok.content):
            out.append(tok)
            continue
        pos = 0
        for m in pattern.finditer(tok.content):
            if m.start() > pos:
                out.append(_text(tok.content[pos:m.start()]))
            a = Token("link_open", "a", 1)
            a.attrSet("href", f"#claim-{m.group(0)}")
            out += [a, _text(m.group(0)), Token("link_close", "a", -1)]
            pos = m.end()
        if pos < len(tok.content):
            out.append(_text(tok.content[pos:]))
    return out


def _text(s: str) -> Token:
    t = Token("text", "", 0)
    t.content = s
    return t


def _cell_text(tokens: list[Token], k: int) -> str:
    """Plain text of the inline token after tokens[k] (a th/td open)."""
    inline = tokens[k + 1] if k + 1 < len(tokens) and tokens[k + 1].type == "inline" else None
    return inline.content if inline else ""


def render(markdown: str, base: Path, claim_ids: list[str] = (), title: str | None = None,
           full_texts: dict[str, str] | None = None) -> str:
    """The HTML page for ``markdown``; images are resolved relative to ``base`` and inlined.
    ``full_texts``: {a shortened table cell: its full text}, shown as the cell's tooltip."""
    full_texts = full_texts or {}
    # Raw HTML off: text from the artifacts ("<title>", "<b>") is escaped by markdown-it, never interpreted.
    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = _keep_markers(md.parse(markdown))
    light = _light_pngs(tokens, Path(base))
    ids = sorted({str(i) for i in claim_ids if str(i).strip()}, key=len, reverse=True)
    pattern = re.compile(r"(?<![\w-])(?:" + "|".join(map(re.escape, ids)) + r")(?![\w-])") if ids else None
    used: set[str] = set()
    toc: list[tuple[int, str, str]] = []
    anchored: set[str] = set()
    header_cols: list[str] = []
    sentence = ""
    col = 0
    for k, tok in enumerate(tokens):
        if tok.type == "heading_open" and tok.tag in ("h2", "h3"):
            text = tokens[k + 1].content
            slug = _slug(text, used)
            tok.attrSet("id", slug)
            toc.append((int(tok.tag[1]), text, slug))
        elif tok.type == "thead_open":
            header_cols, sentence = [], ""
        elif tok.type == "th_open":
            header_cols.append(_cell_text(tokens, k))
        elif tok.type == "tr_open":
            col = 0
            if "the paper's sentence" in header_cols:
                row_end = next(j for j in range(k, len(tokens)) if tokens[j].type == "tr_close")
                cells = [j for j in range(k, row_end) if tokens[j].type == "td_open"]
                at = header_cols.index("the paper's sentence")
                here = _cell_text(tokens, cells[at]) if at < len(cells) else ""
                if here:   # later rows of a claim leave the cell blank: the sentence above holds
                    sentence = full_texts.get(here, here)
            first = tokens[k + 1] if k + 1 < len(tokens) else None
            if first is not None and first.type == "td_open" and header_cols[:1] == ["id"]:
                cid = _cell_text(tokens, k + 1)
                if cid and cid not in anchored:   # first row of a claim (several readings may follow)
                    tok.attrSet("id", f"claim-{cid}")
                    anchored.add(cid)
        elif tok.type == "td_open":
            name = header_cols[col] if col < len(header_cols) else ""
            col += 1
            text = _cell_text(tokens, k)
            if text in full_texts:
                tok.attrSet("title", full_texts[text])
            if name == "verdict":
                tok.attrSet("class", "verdict-" + re.sub(r"[^a-z]+", "-", text.lower()).strip("-"))
                if "the paper's sentence" in header_cols and sentence:
                    tok.attrSet("title", sentence)
        if tok.type == "inline" and tok.children:
            for child in tok.children:
                if child.type == "image":
                    uri = _inline_image(child.attrGet("src") or "", Path(base), light)
                    if uri:
                        child.attrSet("src", uri)
                    else:
                        child.attrSet("src", "")
                        child.attrSet("data-missing", "true")
            tok.children = _link_ids(tok.children, pattern)
    body = md.renderer.render(tokens, md.options, {})
    nav = md.render(_toc_markdown(toc)) if toc else ""
    heading = title or next((t.content for k, t in enumerate(tokens[1:]) if tokens[k].tag == "h1"), "Report")
    esc = md.renderer.rules["text"]
    page_title = esc([_text(heading)], 0, md.options, {})
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>{page_title}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
            f"{_with_toc(body, nav)}<script>{JS}</script>\n"
            "</body>\n</html>\n")


def _with_toc(body: str, nav: str) -> str:
    """The table of contents right after the page's title (or first, without one)."""
    toc = f"<nav class=\"toc\"><strong>Contents</strong>\n{nav}</nav>\n"
    head, sep, rest = body.partition("</h1>\n")
    return head + sep + toc + rest if sep else toc + body


def _toc_markdown(entries: list[tuple[int, str, str]]) -> str:
    """Nested Markdown list of links to the h2/h3 headings (rendered by the same parser)."""
    out = []
    for level, text, slug in entries:
        label = re.sub(r"([\\\[\]])", r"\\\1", text)
        out.append("  " * (level - 2) + f"- [{label}](#{slug})")
    return "\n".join(out) + "\n"

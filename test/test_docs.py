"""Every relative link in README.md and doc/*.md points at a file and heading that exist."""

from pathlib import Path
import re

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / 'README.md', *sorted((ROOT / 'doc').glob('*.md'))]
LINK = re.compile(r'!?\[[^\]]*\]\(([^)\s]+)\)')


def outside_code(text: str) -> str:
    """Drop fenced code blocks and inline code from markdown text."""
    prose = re.sub(r'^```.*?^```', '', text, flags=re.S | re.M)
    return re.sub(r'`[^`\n]*`', '', prose)


def anchors(page: Path) -> set:
    """
    Return the heading anchors of a page as GitHub makes them.

    Lower case, punctuation dropped, '-' for spaces, '-1', '-2' for repeats.
    """
    seen = {}
    result = set()
    prose = re.sub(r'^```.*?^```', '', page.read_text(), flags=re.S | re.M)
    for heading in re.findall(r'^#{1,6} +(.+?) *$', prose, flags=re.M):
        slug = re.sub(r'[^\w\- ]', '', heading.lower()).replace(' ', '-')
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        result.add(slug if count == 0 else f'{slug}-{count}')
    return result


@pytest.mark.parametrize('page', PAGES, ids=[p.name for p in PAGES])
def test_relative_links_resolve(page):
    broken = []
    for target in LINK.findall(outside_code(page.read_text())):
        if re.match(r'[a-z]+:', target):
            continue                                  # http(s), mailto: not checked here
        path, _, anchor = target.partition('#')
        linked = (page.parent / path).resolve() if path else page
        if not linked.exists():
            broken.append(f'{target}: no file {linked.relative_to(ROOT)}')
        elif anchor and linked.suffix == '.md' and anchor not in anchors(linked):
            broken.append(f'{target}: no heading with anchor #{anchor} in {linked.name}')
    assert broken == [], f'{page.relative_to(ROOT)}: broken links: {broken}'


def test_readme_is_a_front_page_that_links_every_doc_page():
    readme = (ROOT / 'README.md').read_text()
    assert len(readme.splitlines()) <= 300
    unlinked = [p.name for p in PAGES[1:] if f'](doc/{p.name}' not in readme]
    assert unlinked == [], f'doc pages not linked from README.md: {unlinked}'


def test_nothing_points_outside_the_project():
    # the reference notes outside the repository are not shipped: doc/ carries what is needed
    files = [*PAGES, *sorted((ROOT / 'zmp_lqr_ros').rglob('*.py')),
             *sorted((ROOT / 'test').glob('*.py')), *sorted((ROOT / 'launch').glob('*.py')),
             *sorted((ROOT / 'config').glob('*.yaml')), ROOT / 'setup.py', ROOT / 'Makefile']
    this = Path(__file__).resolve()
    offenders = [str(p.relative_to(ROOT)) for p in files
                 if p != this and any(outside in p.read_text()
                                      for outside in ('../shared', '/work/'))]
    assert offenders == []


def test_layout_page_names_every_module():
    layout = (ROOT / 'doc' / 'layout.md').read_text()
    modules = [p for p in (ROOT / 'zmp_lqr_ros').rglob('*.py') if p.name != '__init__.py']
    assert len(modules) > 50                                # the package, not an empty glob
    missing = [str(p.relative_to(ROOT)) for p in sorted(modules)
               if f'`{p.relative_to(ROOT)}`' not in layout]
    assert missing == [], f'modules missing from doc/layout.md: {missing}'
    assert '](doc/layout.md)' in (ROOT / 'README.md').read_text()

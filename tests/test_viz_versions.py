"""Every figure and page the toolkit writes records its format and version."""

from PIL import Image

from sixdtg import format as fmt
from sixdtg.viz.charts import task_bar_chart
from sixdtg.viz.leaderboard_page import leaderboard_page


def test_png_figures_and_pages_record_their_format(tmp_path):
    """A PNG figure records its format and version in a text chunk, and a page in a meta tag."""
    result = {
        "method": "m",
        "split": "test",
        "n_triplets": 1,
        "metrics": {"success_rate@all": {"mean": 0.5}},
        "breakdowns": {"task": {"cut": {"success_rate@all": 0.5}}},
    }
    png = task_bar_chart(result, tmp_path / "c.png", metrics=["success_rate@all"])
    assert Image.open(png).text["sixdtg:format"] == f"{fmt.FIGURE_FORMAT} v{fmt.FIGURE_VERSION}"
    page = leaderboard_page(None, tmp_path / "lb.html").read_text()
    assert f'<meta name="sixdtg-format" content="{fmt.PAGE_FORMAT} v{fmt.PAGE_VERSION}">' in page

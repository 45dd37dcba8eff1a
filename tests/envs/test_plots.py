"""atc_env/plots.py: the one PNG writer every command and benchmark uses."""

import matplotlib.image

from atc_env.plots import DPI, pyplot, save_png


def test_save_png_writes_the_figure_whole_and_closes_it(tmp_path):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(4, 2))
    ax.fill_between([0, 1], [0, 0], [1, 1], color="red")
    path = tmp_path / "figure.png"
    save_png(fig, path)
    image = matplotlib.image.imread(path)
    assert image.shape[:2] == (2 * DPI, 4 * DPI)  # inches x dots per inch
    red = (image[..., 0] > 0.9) & (image[..., 1] < 0.1) & (image[..., 2] < 0.1)
    assert red.mean() > 0.3  # the drawing is in the file, not a blank canvas
    assert fig.number not in plt.get_fignums()  # closed: a long run does not pile up figures
    assert [p.name for p in tmp_path.iterdir()] == ["figure.png"]  # no temporary file left


def test_pyplot_draws_without_a_display():
    assert pyplot().get_backend().lower() == "agg"

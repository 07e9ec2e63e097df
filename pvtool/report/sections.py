"""The report's sections, described once and walked by both renderers: the HTML
(:mod:`pvtool.report.html`, one ``<section>`` per :class:`Section`) and the PDF
(:mod:`pvtool.report.pdf`, one A4 page per :class:`Page`, more when its tables continue).

In order, with their conditions (:func:`report_sections`):

1. ``summary``: the summary table (the PDF's title page adds the savings table);
2. ``scenario-<key>``, one per scenario: the paper's five-panel figure (Figs. 4-7) and the
   scenario's table;
3. ``comparisons``: tracking error after switches into tracking modes (figure and
   table), supply energy (figure and savings table);
4. ``floor``, only with energy floors (``pvtool report --floor``) of the folder's
   scenarios: each controller's supply energy above the floor (:mod:`pvtool.report.floors`);
5. ``identification``, only with an identification summary: flow maps and the parameter
   table; the validation figure, the fit table and the residual autocorrelation figure,
   each when the summary has it (their PDF page only when one of them is there); the
   leave-one-log-out cross-validation table when the summary has folds (a PDF page of
   its own, the table growing with the logs); the flow table of every valve and, when
   the summary lists them, the logs it read;
6. ``inputs``: every file the report reads, with its sha256.

Figures are drawn lazily (:attr:`FigureItem.draw`), inside
:func:`pvtool.report.style.report_style`, by the renderer that lays them out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Literal

from matplotlib.figure import Figure, SubFigure

from pvtool.report import figures as F
from pvtool.report import tables as T
from pvtool.report.build import ReportInputs, Scenario
from pvtool.report.floors import floor_table
from pvtool.report.flowsurface import flow_surface_figure
from pvtool.report.provenance import ident_inputs_table, inputs_table
from pvtool.report.style import controller_label, disturbance_note

#: Title of the report (HTML and PDF).
REPORT_TITLE = "Programmable-valve boom: simulation report"
#: Largest PDF height of the tracking comparison (in), so that its table (two rows per
#: scenario) fits under it on the page with up to five scenarios; with more, the figure
#: takes up to :data:`TRACKING_PDF_FULL_IN` (its panels readable) and the table continues
#: on the next page.
TRACKING_PDF_MAX_IN = 7.4
TRACKING_PDF_FULL_IN = 10.3

@dataclass(frozen=True)
class FigureItem:
    """A figure: ``draw(fig=None)`` makes a new figure, ``draw(fig=sub)`` draws into a
    (sub-)figure; HTML id ``fig-<key>``; ``pdf_height`` in inches on its PDF page."""

    key: str
    draw: Callable[..., Figure | SubFigure]
    caption: str
    pdf_height: float


@dataclass(frozen=True)
class TableItem:
    """A table, with how the PDF draws it: font size (pt), cell text wrapped at
    ``max_chars``, ``half_width``: in one of two columns, with the table's
    ``short_columns``. ``in_html``: False for a table only the PDF repeats."""

    table: T.Table
    fontsize: float = 7.5
    max_chars: int = 48
    half_width: bool = False
    in_html: bool = True


@dataclass(frozen=True)
class Heading:
    """A sub-heading within a section (HTML ``<h3>``; the PDF's pages have their own)."""

    text: str


Item = FigureItem | TableItem | Heading


@dataclass(frozen=True)
class Page:
    """What one PDF page shows (its tables continued on the next pages when they do not
    fit), and the part of its section's HTML it makes.

    ``title`` is the page's line in the PDF contents. ``layout``: ``"title"`` (the PDF's
    title page: provenance, controllers, then these tables, the contents and the notices),
    ``"figures"`` (the figures stacked at the top, the tables under them) or ``"tables"``
    (``heading``, ``intro``, the half-width tables in two columns, then the others).
    ``intro`` is a paragraph (in the HTML too). ``stacked``: on a ``"figures"`` page, each
    figure in a sub-figure of its own even when there is one (a page whose figures come
    and go keeps their layout).
    """

    title: str
    items: tuple[Item, ...]
    layout: Literal["title", "figures", "tables"] = "figures"
    heading: str = ""
    intro: str = ""
    stacked: bool = False


@dataclass(frozen=True)
class Section:
    """A section: HTML anchor ``key``, heading ``title`` and its pages."""

    key: str
    title: str
    pages: tuple[Page, ...]


def _scenario_section(sc: Scenario) -> Section:
    main, base = controller_label(F.MAIN_CONTROLLER), controller_label(F.BASELINE_CONTROLLER)
    energy = ("supply energy of the simulated load-sensing pump" if sc.supply == "load-sensing"
              else "supply energy with the constant-pressure supply and the paper's "
                   "anticipated load-sensing figure")
    caption = (f"{sc.title}, {main}: (a) tracking error z1; (b) angular velocity, desired "
               f"and actual; (c) chamber pressures with P0; (d) {energy} ({base} for "
               "reference); (e) working mode.")
    if disturbance_note(sc.disturbance):
        caption += " " + disturbance_note(sc.disturbance)
    fig = FigureItem(f"scenario-{sc.key}", partial(F.scenario_figure, sc), caption, 6.4)
    flow = FigureItem(f"energy-flow-{sc.key}", partial(F.energy_flow_figure, sc),
                      "Where each controller's supply energy goes over the run: net "
                      "mechanical work, throttling per valve and compression add up to the "
                      "supply energy (marked); the table splits them by phase.", 3.0)
    return Section(f"scenario-{sc.key}", sc.title,
                   (Page(sc.title, (fig, TableItem(T.scenario_table(sc), fontsize=6.5))),
                    Page(f"{sc.title}: energy", (flow, TableItem(
                        T.energy_breakdown_table(sc), fontsize=6.0)), stacked=True)))


def _comparisons_section(inputs: ReportInputs) -> Section:
    m = inputs.matrix
    tracking = FigureItem(
        "tracking-comparison", partial(F.tracking_comparison_figure, m),
        "Tracking error of the off-side ARC against the constant-P0 ARC; the ticks along "
        "the top of each panel mark each controller's mode changes (all of them; the table "
        "takes the error after the switches into tracking modes).",
        min(1.0 + 1.7 * len(m.scenarios),
            TRACKING_PDF_MAX_IN if len(m.scenarios) <= 5 else TRACKING_PDF_FULL_IN))
    energy = FigureItem(
        "energy-bars", partial(F.energy_bars_figure, m),
        "Simulated supply energy per controller and scenario, with the constant-pressure "
        "supply and with a load-sensing pump.", 5.6)
    return Section("comparisons", "Comparisons", (
        Page("Tracking error after switches into tracking modes",
             (tracking, TableItem(T.comparison_table(m)))),
        Page("Supply energy and savings", (energy, TableItem(T.savings_table(m))))))


def _identification_section(inputs: ReportInputs) -> Section:
    assert inputs.ident is not None
    ident = inputs.ident.summary
    flow = FigureItem(
        "flow-maps", partial(F.flow_map_figure, ident),
        "Identified and nominal flow table of each valve (flow at a 1 MPa drop) with a band "
        "of \u00b12 standard errors; grey: openings the logs did not excite, where the "
        "nominal table is kept.", 7.3)
    pages = [Page("Identification: flow maps and parameters",
                  (flow, TableItem(T.ident_parameter_table(ident)))),
             Page("Identification: flow surfaces", (FigureItem(
                 "flow-surfaces", partial(flow_surface_figure, ident),
                 "Steady-state flow Q(\u0394P, command) = K(command - deadband) "
                 "sqrt(\u0394P) (Eq. (5)) of each valve's model table: identified knots, "
                 "nominal where not identified; pvtool export --format flowmap writes it "
                 "as CSV.", 8.0),))]
    fit: list[Item] = []
    if ident.validation is not None:
        fit.append(FigureItem("validation", partial(F.validation_figure, ident),
                              "Measured and free-run simulated chamber pressures on the "
                              "validation log.", 4.4))
    fit_table = T.ident_fit_table(ident)
    if fit_table is not None:
        fit.append(TableItem(fit_table, max_chars=80))
    if ident.residual_autocorr is not None:
        fit.append(FigureItem("residual-autocorr", partial(F.autocorr_figure, ident),
                              "Autocorrelation of the pressure residuals.", 2.5))
    if fit:
        pages.append(Page("Identification: validation and model fit", tuple(fit),
                          stacked=True))
    folds = T.ident_crossval_table(ident)
    if folds is not None:  # a page of its own: one row per identification log
        pages.append(Page("Identification: cross-validation", (TableItem(
            folds, fontsize=7.5, max_chars=70),), layout="tables",
            heading="Cross-validation"))
    tables: list[Item] = [Heading("Flow tables")]
    tables += [TableItem(T.ident_knot_table(name, v), fontsize=7.0, max_chars=30,
                         half_width=True) for name, v in ident.valves.items()]
    logs = ident_inputs_table(ident)
    if logs is not None:
        tables += [Heading("Identification inputs"),
                   TableItem(logs, fontsize=6.5, max_chars=64)]
    pages.append(Page("Identification: flow tables", tuple(tables), layout="tables",
                      heading="Identified flow tables"))
    return Section("identification", "Identification", tuple(pages))


def report_sections(inputs: ReportInputs) -> tuple[Section, ...]:
    """The sections of the report of ``inputs``, in order (see the module docstring)."""
    m = inputs.matrix
    summary = Section("summary", "Summary", (Page("Summary", (
        TableItem(T.summary_table(m)), TableItem(T.savings_table(m), in_html=False)),
        layout="title"),))
    sections = [summary, *(_scenario_section(sc) for sc in m.scenarios),
                _comparisons_section(inputs)]
    floors = floor_table(inputs.floors, m)
    if floors.rows:
        sections.append(Section("floor", "Energy floor", (Page(
            "Energy floor", (TableItem(floors, fontsize=6.5, max_chars=40),),
            layout="tables", heading="Energy floor",
            intro="How close each controller gets to the least supply energy found for "
                  "the same move."),)))
    if inputs.ident is not None:
        sections.append(_identification_section(inputs))
    sections.append(Section("inputs", "Inputs", (Page(
        "Input files and their sha256", (TableItem(inputs_table(inputs), fontsize=6.5,
                                                   max_chars=64),),
        layout="tables", heading="Inputs",
        intro="Every number in this report is computed from these files when the report "
              "is made."),)))
    return tuple(sections)

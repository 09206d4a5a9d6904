"""The report: each section's text is its own (built from the data it claims to describe), two
builds from the same data are byte-identical, and the README's summary is the report's.

The data is the session's QUICK pipeline run (``quick_run`` in conftest.py), shared with
test_figures_pipeline.py.
"""

import re
from pathlib import Path

import numpy as np

import pytest

from replication.analysis import calibration, evidence, runs
from replication.pipeline.make_figures import code_commit
from replication.report import build, claims, inputs
from replication.report.sections import summary

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def ctx(quick_run):
    data, out, _, _ = quick_run
    return runs.Context(data, out, quick=True, root=ROOT, commit=code_commit(ROOT, [data, out]),
                        deviations=ROOT / "paper" / "deviations.md")


def _section(ctx, name):
    return dict(build.SECTIONS)[name](ctx)


@pytest.mark.slow
def test_every_section_is_a_function_of_the_context_and_has_a_heading(ctx):
    for name, fn in build.SECTIONS:
        text = fn(ctx)
        assert text.strip(), name
        assert text.lstrip().startswith("#"), name


@pytest.mark.slow
def test_calibration_section_names_its_own_result(ctx):
    agg = calibration.aggregate(runs.calibration_table(ctx))
    o = calibration.outcome(agg)
    b = o["chosen"]
    text = _section(ctx, "calibration")
    assert f"(ζ, η, q0) = ({b.zeta:g}, {b.eta:g}, {b.q0:g})" in text
    assert f"behaviour on {b.behaviour:.1%} of its greedy paths" in text
    assert f"greedy secrecy rate {b.greedy_avg_secrecy_rate:.4f}" in text
    assert f"{o['n_landing']} of {o['n_settings']} settings land" in text
    assert "disjoint from the seeds of every reported run" in text
    assert "Note:" not in text and "C4" not in text  # not another section's sentence


@pytest.mark.slow
def test_summary_and_claims_sections_carry_the_rules_verdicts(ctx):
    cv = runs.learning_curves(ctx)
    ge = evidence.greedy_exact(ctx)
    expected = [claims.claim_c1(runs.fig2_behaviour(ctx)), claims.claim_c2(cv, ge),
                claims.claim_c3(cv), claims.claim_c4(cv, ge)]
    text, table = _section(ctx, "summary"), _section(ctx, "claims")
    for c in expected:
        assert f"**{c.id} ({c.figure}) — {c.verdict}** (primary reading; reproduced in " in text
        assert f"Rule: {c.rule}." in text
        assert f"| **{c.verdict}** | " in table and f" | {c.rule} | " in table
    for cid in ("C5", "C6", "C7"):  # the claims of the paper's text (D40)
        assert f"**{cid} (" in text and f"| {cid} |" in table
    # every claim's summary line in the declared words (D39), with its specification curve
    assert len(re.findall(r"reproduced in \d+ of \d+ readings, partly in \d+, not reproduced "
                          r"in \d+", text)) == 7
    assert table.count("multiverse_C") >= 14
    assert text.count(build.SUMMARY_BEGIN) == 1 and text.count(build.SUMMARY_END) == 1


@pytest.mark.slow
def test_mechanism_section_shows_the_measured_reward_terms(ctx):
    rt = evidence.reward_terms(ctx)
    text = _section(ctx, "mechanism")
    for _, r in rt.iterrows():
        assert f"| {r.alpha:g} | {r['R_sec']:.1f} | {r['zeta/d_u']:.1f} |" in text
        # the terms add up to the logged return
        assert sum(r[k] for k in evidence.TERMS) == pytest.approx(r["logged"], rel=1e-3)


@pytest.mark.slow
def test_comparison_section_leads_with_exact_values(ctx):
    t = runs.comparison_table(ctx).set_index("policy")
    text = _section(ctx, "comparison")
    header = next(line for line in text.splitlines() if line.startswith("| policy"))
    assert header.index("exact_avg_secrecy_rate") < header.index("| avg_secrecy_rate")
    assert f"{t.loc['straight_line', 'exact_avg_secrecy_rate']:.4f}" in text
    assert "seeds x paths" in text and "| paths |" in text
    sentence = summary.distance_sentence(runs.comparison_table(ctx))
    assert sentence.index("exact") < sentence.index("Cross-check")


@pytest.mark.slow
def test_header_cites_the_code_commit_and_links_resolve(ctx):
    assert ctx.commit in _section(ctx, "header") and "unknown" not in ctx.commit
    ctx.figures.mkdir(parents=True, exist_ok=True)
    for line in _section(ctx, "recordings").splitlines():
        if line.startswith("- `"):
            assert (ROOT / line[3:-1]).resolve().exists(), line


@pytest.mark.slow
def test_two_builds_are_byte_identical(ctx):
    first = build.build_markdown(ctx)
    inputs.cache_clear()
    assert build.build_markdown(ctx).encode() == first.encode()


def test_summary_block_round_trip(tmp_path):
    rep = tmp_path / "REPLICATION.md"
    readme = tmp_path / "README.md"
    rep.write_text(f"# r\n\n{build.SUMMARY_BEGIN}\n- new\n{build.SUMMARY_END}\n")
    readme.write_text(f"intro\n{build.SUMMARY_BEGIN}\nold\n{build.SUMMARY_END}\nrest\n")
    build.write_readme_summary(rep, readme)
    assert readme.read_text() == f"intro\n{build.SUMMARY_BEGIN}\n- new\n{build.SUMMARY_END}\nrest\n"


def test_readme_summary_matches_the_committed_report():
    readme = (ROOT / "README.md").read_text()
    rep = (ROOT / "paper" / "REPLICATION.md").read_text()
    assert build.summary_block(readme) == build.summary_block(rep)


def test_report_code_never_uses_package_default_configs():
    mods = [p for p in (ROOT / "replication" / "report").rglob("*.py")]
    mods += [ROOT / "replication" / "analysis" / f"{m}.py" for m in ("runs", "evidence")]
    for mod in mods:
        src = mod.read_text()
        assert "RunConfig()" not in src, mod
        assert "except (runs.MissingDataError, AttributeError)" not in src, mod


def test_split_rewards_adds_up_on_the_sample():
    from replication.data import load_config, load_steps

    p = ROOT / "data" / "sample" / "sample.mcap"
    cfg = load_config(p)
    df = evidence.split_rewards(evidence.tables_of(cfg), cfg, load_steps(p, slice(0, 500)))
    assert np.allclose(df[list(evidence.TERMS)].sum(axis=1), df["logged"], rtol=1e-4, atol=5)
    assert set(df["r_f"].unique()) <= {0.0, cfg.reward.r_f}


def test_header_lists_each_experiments_seeds_and_the_bootstrap_factor():
    from replication.report.sections import header
    text = header.seeds_text(quick=False)
    assert "fig3_fig4 10 seeds (0-9) x 200,000 episodes" in text
    assert "calibration 2 seeds (100, 101) x 200,000 episodes" in text
    assert header.seeds_text(quick=True).count("calibration 1 seed (100)") == 1
    # t_{0.975,4} / z_{0.975} * sqrt(5/4) = 2.7764 / 1.9600 * 1.1180
    assert header.undercover(5) == pytest.approx(1.5838, abs=1e-4)
    assert header.undercover(10) == pytest.approx(1.2166, abs=1e-4)

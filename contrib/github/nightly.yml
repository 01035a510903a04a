# GitHub Actions: the small nightly suite every night, its history kept on the
# `nightly-history` branch, the report published as the run's artifact and summary.
# Copy to .github/workflows/nightly.yml. A regression fails the job (exit status 1),
# which GitHub notifies; the history and report are saved either way.
name: nightly benchmarks
on:
  schedule:
    - cron: "30 2 * * *"
  workflow_dispatch:
permissions:
  contents: write
jobs:
  nightly:
    runs-on: ubuntu-latest
    container: debian:12
    timeout-minutes: 120
    steps:
      - run: apt-get update && apt-get install -y git ca-certificates
      - uses: actions/checkout@v4
      - name: history (branch nightly-history)
        run: |
          git config --global --add safe.directory "$PWD"
          if git fetch origin nightly-history; then
            git worktree add -B nightly-history history origin/nightly-history
          else  # the first night: an empty branch of its own
            git worktree add --detach history && (cd history && git checkout --orphan nightly-history && git rm -rfq .)
          fi
      - name: set up (Debian packages, the torch venv, the build)
        run: bash -c 'source scripts/setup.sh && cargo build --release'
      - name: the night
        id: night
        run: scripts/famjoco nightly suites/nightly.toml --history history --label "${GITHUB_SHA::12}"
      - name: publish the report
        if: always()
        run: cat history/report/README.md >> "$GITHUB_STEP_SUMMARY"
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: nightly-report
          path: history/report
      - name: keep the history
        if: always()
        run: |
          cd history
          git add history.jsonl report
          git -c user.name=famjoco-nightly -c user.email=nightly@invalid commit -m "night $(date -u +%F)" || true
          git push origin nightly-history

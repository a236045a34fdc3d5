#!/usr/bin/env bash
# pointao convert against PotreeConverter 2 (poisson) on the same inputs, in
# turn, three rounds, each process timed by GNU time (wall s, peak RSS KB);
# then the size of each output: docs/benchmarks.md's "Against PotreeConverter 2" table.
# Within a round every input is converted by pointao, then by PotreeConverter,
# so both see the same load; the medians of a noisy machine compare only so.
#
# usage: tools/potree_vs.sh POTREECONVERTER INPUT.las|INPUT.laz...
#   (the arguments in any order: those ending in .las or .laz are the inputs,
#   so the older `tools/potree_vs.sh scene15.las build/PotreeConverter` still works)
#   env POINTAO (default target/release/pointao), WORK_DIR (default a
#   temporary folder), ROUNDS (default 3), BROTLI=1 adds PotreeConverter
#   --encoding BROTLI to each round.
set -euo pipefail
potree=
inputs=()
for arg in "$@"; do
    case "${arg,,}" in
        *.las | *.laz) inputs+=("$arg") ;;
        *) potree=$arg ;;
    esac
done
[ -n "$potree" ] && [ ${#inputs[@]} -ge 1 ] || { echo "usage: $0 POTREECONVERTER INPUT..." >&2; exit 2; }
pointao=${POINTAO:-target/release/pointao}
work=${WORK_DIR:-$(mktemp -d)}
rounds=${ROUNDS:-3}
command -v /usr/bin/time >/dev/null || { echo "GNU time is missing (apt-get install time)" >&2; exit 1; }
for round in $(seq "$rounds"); do
    for input in "${inputs[@]}"; do
        name=$(basename "$input")
        rm -rf "$work/pointao" "$work/potree" "$work/potree-brotli"
        /usr/bin/time -f "$name pointao %e s %M KB" "$pointao" convert "$input" -o "$work/pointao" -q
        /usr/bin/time -f "$name potree-uncompressed %e s %M KB" "$potree" "$input" -o "$work/potree" -m poisson > /dev/null
        if [ "${BROTLI:-0}" = 1 ]; then
            /usr/bin/time -f "$name potree-brotli %e s %M KB" "$potree" "$input" -o "$work/potree-brotli" \
                -m poisson --encoding BROTLI > /dev/null
        fi
        du -sb "$work"/pointao "$work"/potree* | sed "s|^|$name |"
    done
done
uptime

#!/usr/bin/env bash
# The bash completion of clpsweep, driven as bash drives it: COMP_WORDS and
# COMP_CWORD set for a command line, the completion function called, its
# COMPREPLY checked.
# Usage: completion_test.sh client/clpsweep.bash-completion build/client/clpsweep
set -euo pipefail
source "$1"
clpsweep_bin=$2
failed=0

# complete WORD... : the completions of the last word of `clpsweep WORD...`.
complete_line() {
  COMP_WORDS=("$clpsweep_bin" "$@")
  COMP_CWORD=$(($# ))
  COMPREPLY=()
  _clpsweep
  printf '%s\n' "${COMPREPLY[@]}"
}

expect() {  # expect DESCRIPTION EXPECTED GOT
  if [[ $2 != "$3" ]]; then
    echo "FAIL: $1: expected [$2], got [$3]" >&2
    failed=1
  else
    echo "ok: $1"
  fi
}

expect "a command from its first letters" "simulate" "$(complete_line sim)"
expect "commands sharing a prefix" $'stats\nstatus' "$(complete_line stat)"
expect "the command after the options before it" "surface" \
  "$(complete_line --server 127.0.0.1:7461 surf)"
expect "a command's options" "--metric" "$(complete_line surface 1 --met)"
expect "options before the command" "--token-file" "$(complete_line --tok)"
expect "an option of plot" "--where" "$(complete_line plot 1 --whe)"
cd "$(mktemp -d)"
touch mine.json
expect "a file name" "mine.json" "$(complete_line run mi)"
exit $failed

#!/bin/sh
# The help cannot name an option that the parser refuses: every --word in `bgsim COMMAND --help`
# is given to that command alone (the command stops at a missing value or operand before any
# work), and none may be called unknown. Every command that the help lists must dispatch: an
# option it does not declare is an unknown option, not an unknown command.
# Usage: help_matches_parser.sh BGSIM
b=$1
commands=$("$b" help --commands) || exit 1
test -n "$commands" || { echo "no commands listed"; exit 1; }
n=0
for c in $commands; do
  "$b" "$c" --no-such-option > /dev/null 2> err.txt
  rc=$?
  grep -q "unknown option '--no-such-option'" err.txt || { echo "$c: $(cat err.txt)"; exit 1; }
  test $rc -eq 2 || { echo "$c --no-such-option: exit $rc"; exit 1; }
  words=$("$b" "$c" --help | grep -o -- '--[a-z][a-z-]*' | sort -u)
  for w in $words; do
    "$b" "$c" "$w" < /dev/null > /dev/null 2> err.txt
    if grep -q -e 'unknown option' -e "takes no $w" err.txt; then
      echo "bgsim $c --help names $w, which bgsim $c refuses: $(cat err.txt)"
      exit 1
    fi
    n=$((n + 1))
  done
  # The completion's list is the help's.
  for w in $("$b" help --options "$c"); do
    case $w in -h | --help) continue ;; esac
    "$b" "$c" --help | grep -q -e "$w[ ,]" -e "$w\$" || { echo "$c: $w is not in its help"; exit 1; }
  done
done
echo "$n options named by the help, all taken"

# Bash completion for bgsim, read from bgsim's own help at completion time, so that it cannot
# drift from the options: the commands from `bgsim help`, a command's options from
# `bgsim COMMAND --help`, and file names elsewhere. Installed as
# share/bash-completion/completions/bgsim.
_bgsim() {
  local cur=${COMP_WORDS[COMP_CWORD]}
  local prog=${COMP_WORDS[0]}
  if ((COMP_CWORD == 1)); then
    local commands
    commands=$("$prog" help 2>/dev/null | sed -n 's/^  \([a-z][a-z-]*\)\( .*\)\{0,1\}$/\1/p')
    mapfile -t COMPREPLY < <(compgen -W "$commands help" -- "$cur")
    return
  fi
  if [[ $cur == -* ]]; then
    local options
    options=$("$prog" "${COMP_WORDS[1]}" --help 2>/dev/null | grep -o -- '--[a-z][a-z-]*' | sort -u)
    mapfile -t COMPREPLY < <(compgen -W "$options" -- "$cur")
    return
  fi
  mapfile -t COMPREPLY < <(compgen -f -- "$cur")
}
complete -o filenames -o bashdefault -F _bgsim bgsim

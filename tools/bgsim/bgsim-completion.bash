# Bash completion for bgsim, asked of bgsim itself at completion time, so that it cannot drift
# from the options: `bgsim help --commands` lists the commands and `bgsim help --options COMMAND`
# a command's options, both from the declarations the command line is parsed by
# (tools/bgsim/cli.cpp); file names elsewhere. Installed as share/bash-completion/completions/bgsim.
_bgsim() {
  local cur=${COMP_WORDS[COMP_CWORD]}
  local prog=${COMP_WORDS[0]}
  if ((COMP_CWORD == 1)); then
    local commands
    commands=$("$prog" help --commands 2>/dev/null)
    mapfile -t COMPREPLY < <(compgen -W "$commands" -- "$cur")
    return
  fi
  if [[ $cur == -* ]]; then
    local options
    options=$("$prog" help --options "${COMP_WORDS[1]}" 2>/dev/null)
    mapfile -t COMPREPLY < <(compgen -W "$options" -- "$cur")
    return
  fi
  mapfile -t COMPREPLY < <(compgen -f -- "$cur")
}
complete -o filenames -o bashdefault -F _bgsim bgsim

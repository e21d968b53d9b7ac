#pragma once
/// @file The command line's own reference, generated from its CLI11 definition so that it cannot
/// drift from it: the qbeamd(1) manual page and a bash completion script.

#include <CLI/CLI.hpp>
#include <iosfwd>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace qbeam::daemon {

/// The values an option takes from a closed set ("--preset": paper, fine, light-friction,
/// paper-rig), for the completion; options not listed complete file names when they take a value.
using OptionChoices = std::map<std::string, std::vector<std::string>, std::less<>>;

/// qbeamd(1) in man(7) macros: every visible subcommand with its options, their descriptions and
/// footers, then the files, exit statuses and where the documentation is.
void print_man_page(const CLI::App& app, std::string_view version, std::ostream& out);

/// A bash completion function for `complete -F`: subcommands first, then each one's options, and
/// the values of the options in `choices` (file names for the other options that take a value).
void print_bash_completion(const CLI::App& app, const OptionChoices& choices, std::ostream& out);

}  // namespace qbeam::daemon

// Decimal text for doubles: the shortest that reads back as the same double.
#ifndef CLPSWEEP_COMMON_NUMBER_H_
#define CLPSWEEP_COMMON_NUMBER_H_

#include <string>

namespace clpsweep {

// The shortest decimal (C++'s std::to_chars) that parses back to exactly v:
// 0.3 for the double nearest 0.3, not 0.29999999999999999; -0 for -0.0;
// "nan", "inf" and "-inf" for the values that have no digits, which callers
// that must not print them check for first.
std::string RoundTrip(double v);

}  // namespace clpsweep

#endif  // CLPSWEEP_COMMON_NUMBER_H_

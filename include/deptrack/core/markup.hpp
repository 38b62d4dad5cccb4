#pragma once
// Text set into HTML or XML (the report's page, KML).

#include <string>
#include <string_view>

namespace deptrack {

// &, <, >, " and ' as entities.
std::string EscapeMarkup(std::string_view s);

}  // namespace deptrack

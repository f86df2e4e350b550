# Fails when the viewer bundle could not sit inside an inline <script> element.
file(READ ${BUNDLE} text)
string(FIND "${text}" "</script" at)
if(NOT at EQUAL -1)
  message(FATAL_ERROR "${BUNDLE} contains \"</script\" at ${at}: it cannot be inlined")
endif()

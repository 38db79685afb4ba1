// Reading floating-point numbers from streams in the portable module (linked into it by
// native/CMakeLists.txt when GDPNET_PORTABLE=ON).
//
// The portable module carries its own copy of libc++, whose std::num_get reports a number
// that underflows to a subnormal value (an OBJ or ASCII PLY coordinate such as
// 6.30584309e-44, which gdpnet's own writer produces for values near zero) as a failure:
// the stream's failbit is set and OpenMesh's readers then lose the rest of the file.
// libstdc++, which the developer build uses, accepts such numbers. This facet parses the
// same characters as libc++ does, in the "C" locale, and keeps underflowed values (subnormal
// or zero) instead of failing; overflow still fails as before. It is installed into the
// global C++ locale of the module's private libc++ when the module is loaded: that locale
// belongs to this module alone (the C library's locale, setlocale, is not touched), so no
// other code in the host process is affected.
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <ios>
#include <iterator>
#include <locale>
#include <string>
#include <type_traits>

#include <locale.h>

namespace {

class FloatInput : public std::num_get<char> {
 public:
  FloatInput() : std::num_get<char>(0), c_locale_(newlocale(LC_ALL_MASK, "C", static_cast<locale_t>(nullptr))) {}
  ~FloatInput() override {
    if (c_locale_) freelocale(c_locale_);
  }

 protected:
  iter_type do_get(iter_type in, iter_type end, std::ios_base& io, std::ios_base::iostate& err,
                   float& v) const override {
    return get_floating(in, end, io, err, v);
  }
  iter_type do_get(iter_type in, iter_type end, std::ios_base& io, std::ios_base::iostate& err,
                   double& v) const override {
    return get_floating(in, end, io, err, v);
  }
  iter_type do_get(iter_type in, iter_type end, std::ios_base& io, std::ios_base::iostate& err,
                   long double& v) const override {
    return get_floating(in, end, io, err, v);
  }

 private:
  template <typename T>
  T convert(const char* s, char** stop) const {
    if constexpr (std::is_same_v<T, float>) return strtof_l(s, stop, c_locale_);
    else if constexpr (std::is_same_v<T, double>) return strtod_l(s, stop, c_locale_);
    else return strtold_l(s, stop, c_locale_);
  }

  template <typename T>
  iter_type get_floating(iter_type in, iter_type end, std::ios_base& io, std::ios_base::iostate& err,
                         T& v) const {
    // The characters libc++'s num_get collects for a floating-point field (its "atoms"),
    // with the locale's decimal point; thousands separators are not grouped (as in "C").
    static const char kAtoms[] = "0123456789abcdefxABCDEFX+-pPiInN";
    const char point = std::use_facet<std::numpunct<char>>(io.getloc()).decimal_point();
    std::string field;
    for (; in != end && field.size() < 256; ++in) {
      const char c = *in;
      if (c == point) field += '.';
      else if (c != '\0' && std::strchr(kAtoms, c)) field += c;
      else break;
    }
    err = std::ios_base::goodbit;
    if (in == end) err |= std::ios_base::eofbit;
    if (field.empty() || !c_locale_) {
      v = 0;
      err |= std::ios_base::failbit;
      return in;
    }
    const int saved = errno;
    errno = 0;
    char* stop = nullptr;
    const T x = convert<T>(field.c_str(), &stop);
    const bool range = errno == ERANGE;
    errno = saved;
    if (stop != field.c_str() + field.size()) {
      v = 0;
      err |= std::ios_base::failbit;
    } else {
      v = x;
      if (range && std::isinf(x)) err |= std::ios_base::failbit;  // overflow fails; underflow is kept
    }
    return in;
  }

  locale_t c_locale_;
};

#if defined(_LIBCPP_VERSION)
struct InstallFloatInput {
  InstallFloatInput() { std::locale::global(std::locale(std::locale(), new FloatInput)); }
} install_float_input;
#endif

}  // namespace
